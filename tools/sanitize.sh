#!/usr/bin/env bash
# `make test-asan` / `make test-tsan`: the suites that do not need LibTorch (geometry, data, KITTI, nuScenes,
# solvers, surface lifting, geometric engine, service and client, deployment, the server as a process) in a tree of
# their own, built with GCC's sanitizers and I2P_WITH_MODEL=OFF. Any report fails the run.
#   asan  AddressSanitizer + UndefinedBehaviorSanitizer (leaks too), build-asan/
#   tsan  ThreadSanitizer, build-tsan/
# Usage: tools/sanitize.sh asan|tsan [JOBS]
set -euo pipefail
kind="${1:?usage: tools/sanitize.sh asan|tsan [JOBS]}"
jobs="${2:-$(nproc)}"
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/.." && pwd)"
supp="$here/sanitizers"
case "$kind" in
  asan) flags="-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer"
        export ASAN_OPTIONS="detect_leaks=1:abort_on_error=1:strict_string_checks=1:detect_stack_use_after_return=1"
        export LSAN_OPTIONS="suppressions=$supp/lsan.supp:print_suppressions=0"
        export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1:suppressions=$supp/ubsan.supp"
        scale=3 ;;
  tsan) flags="-fsanitize=thread -fno-omit-frame-pointer"
        export TSAN_OPTIONS="halt_on_error=1:second_deadlock_stack=1:suppressions=$supp/tsan.supp:report_signal_unsafe=0"
        scale=10 ;;
  *) echo "sanitize: unknown kind '$kind' (asan or tsan)" >&2; exit 2 ;;
esac
# The service tests' timeouts stretch by this factor (tests/service_harness.hpp), as the sanitizers slow them.
export I2P_TEST_TIME_SCALE="${I2P_TEST_TIME_SCALE:-$scale}"
build="$root/build-$kind"
generator=()
command -v ninja >/dev/null && generator=(-G Ninja)
if [ ! -f "$build/CMakeCache.txt" ]; then
  cmake -S "$root" -B "$build" "${generator[@]}" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DI2P_WITH_MODEL=OFF \
    -DI2P_WERROR=OFF -DCMAKE_CXX_FLAGS="$flags" -DCMAKE_C_FLAGS="$flags" \
    -DCMAKE_EXE_LINKER_FLAGS="$flags" -DCMAKE_SHARED_LINKER_FLAGS="$flags"
fi
cmake --build "$build" -j "$jobs"
labels="^(test_geometry|test_data|test_kitti|test_nuscenes|test_solvers|test_surface_lifting|test_geometric_engine|test_service|test_service_units|test_deploy|service_e2e)$"
ctest --test-dir "$build" -L "$labels" -j "$jobs" --output-on-failure --timeout 1200
