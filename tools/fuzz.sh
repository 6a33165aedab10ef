#!/usr/bin/env bash
# `make fuzz FUZZ_SECONDS=N`: builds the libFuzzer targets (tests/fuzz) in build-fuzz/ with clang, ASan and
# UBSan, and runs each for N seconds from the committed seed corpus (tests/fuzz/corpus/<target>/; the
# corpus that grows is build-fuzz/corpus/<target>/). A crash leaves its input in build-fuzz/artifacts/ and
# fails the run; turn it into a regression test in `make test`.
# Usage: tools/fuzz.sh SECONDS [TARGET ...]   (default: every target)
set -euo pipefail
seconds="${1:?usage: tools/fuzz.sh SECONDS [TARGET ...]}"
shift
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/.." && pwd)"
"$here/install-deps.sh" "$here/debian-packages.txt"
"$here/install-deps.sh" "$here/debian-packages-fuzz.txt"
build="$root/build-fuzz"
all=(fuzz_npy fuzz_register_request fuzz_put_prior fuzz_image fuzz_kitti_calib fuzz_velodyne fuzz_server_config
     fuzz_model_config)
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=("${all[@]}")
flags="-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer -g"
generator=()
command -v ninja >/dev/null && generator=(-G Ninja)
if [ ! -f "$build/CMakeCache.txt" ]; then
  CC=clang-14 CXX=clang++-14 cmake -S "$root" -B "$build" "${generator[@]}" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DI2P_FUZZ=ON -DI2P_WITH_MODEL=OFF -DI2P_WERROR=OFF -DBUILD_TESTING=OFF \
    -DCMAKE_CXX_FLAGS="$flags" -DCMAKE_C_FLAGS="$flags" -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=address,undefined"
fi
cmake --build "$build" -j "$(nproc)" --target "${targets[@]}"
export ASAN_OPTIONS="detect_leaks=1:abort_on_error=1"
export LSAN_OPTIONS="suppressions=$here/sanitizers/lsan.supp:print_suppressions=0"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
status=0
for t in "${targets[@]}"; do
  seeds="$root/tests/fuzz/corpus/$t"
  work="$build/corpus/$t"
  artifacts="$build/artifacts/$t/"
  mkdir -p "$work" "$artifacts"
  log="$build/$t.log"
  echo "== $t: $seconds s"
  if "$build/tests/fuzz/$t" -max_total_time="$seconds" -max_len=65536 -timeout=10 -rss_limit_mb=2048 \
       -print_final_stats=1 -artifact_prefix="$artifacts" "$work" "$seeds" >"$log" 2>&1; then
    grep -E "^Done [0-9]+ runs" "$log" || tail -n 3 "$log"
    grep -E "stat::number_of_executed_units|stat::peak_rss_mb" "$log" || true
  else
    status=1
    echo "$t: FAILED (input in $artifacts; log $log)"
    grep -E "ERROR|SUMMARY|Test unit written" "$log" | head -n 5 || tail -n 20 "$log"
  fi
done
exit $status
