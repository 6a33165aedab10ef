# The two commands a new user types: `make demo` and `make test`. Both install what is missing first.
BUILD_DIR ?= build
BUILD_TYPE ?= Release
JOBS ?= $(shell nproc 2>/dev/null || echo 2)
KITTI_ROOT ?= $(abspath ../shared/data/kitti)
GENERATOR := $(shell command -v ninja >/dev/null 2>&1 && echo "-G Ninja")

.PHONY: all deps configure build test test-asan test-tsan fuzz demo bench bench-serving bench-nuscenes bench-robustness bench-model dashboard-snapshot format format-check clean

all: build

deps:
	@tools/install-deps.sh

configure: deps
	@if [ ! -f $(BUILD_DIR)/CMakeCache.txt ]; then \
	  cmake -S . -B $(BUILD_DIR) $(GENERATOR) -DCMAKE_BUILD_TYPE=$(BUILD_TYPE); fi

build: configure
	cmake --build $(BUILD_DIR) -j $(JOBS)

test: build
	ctest --test-dir $(BUILD_DIR) --output-on-failure -j $(JOBS)

# The suites without LibTorch under AddressSanitizer + UBSan, or ThreadSanitizer (own build trees).
test-asan: deps
	@tools/sanitize.sh asan $(JOBS)

test-tsan: deps
	@tools/sanitize.sh tsan $(JOBS)

# The libFuzzer targets (own tree, clang), each run FUZZ_SECONDS from the committed seed corpus.
FUZZ_SECONDS ?= 60
fuzz:
	@tools/fuzz.sh $(FUZZ_SECONDS)

demo: build
	@tools/demo.sh $(BUILD_DIR) "$(KITTI_ROOT)"

bench: build
	@tools/bench.sh $(BUILD_DIR) "$(KITTI_ROOT)" all

# Only the serving-overhead figure of `make bench` (about 1 minute).
bench-serving: build
	@tools/bench.sh $(BUILD_DIR) "$(KITTI_ROOT)" serving

# Only the robustness table of `make bench` (scene families x prior models x levels; about 15 minutes).
bench-robustness: build
	@tools/bench.sh $(BUILD_DIR) "$(KITTI_ROOT)" robustness

# Only the nuScenes rows of `make bench` (a synthetic devkit layout; a few minutes).
bench-nuscenes: build
	@tools/bench.sh $(BUILD_DIR) "$(KITTI_ROOT)" nuscenes

# Only the DPA-I2P network's size, latency and memory (a few minutes); DPA_CHECKPOINT=FILE adds its accuracy row.
bench-model: build
	@tools/bench.sh $(BUILD_DIR) "$(KITTI_ROOT)" model

# Prometheus + two replicas + Redis under two minutes of load; the dashboard's panels into docs/figures.
dashboard-snapshot: build
	@tools/dashboard-snapshot.sh $(BUILD_DIR) docs/figures/dashboard.png

# The C++ sources in the repository's .clang-format (clang-format 14, Debian 12's): `format` rewrites them,
# `format-check` (run by .ci/run) fails on any difference.
FORMAT_FILES = find core proto server client bench tools tests \( -name '*.cpp' -o -name '*.hpp' \) -print0
format: deps
	$(FORMAT_FILES) | xargs -0 clang-format -i

format-check: deps
	@$(FORMAT_FILES) | xargs -0 clang-format --dry-run --Werror && echo "format-check: clean"

clean:
	rm -rf $(BUILD_DIR)
