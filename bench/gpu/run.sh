#!/usr/bin/env bash
# The GPU measurement of issue 6, as one short script for the device machine (PyTorch with CUDA in Python,
# CMake, Ninja; no Debian packages). Eigen's headers travel in the carried folder .eigen (copy
# /usr/include/eigen3 there first: `cp -r /usr/include/eigen3 .eigen` and name .eigen in carry). Builds
# i2p-model-bench against the wheel's LibTorch, then prints one JSON line per measurement: the paper config
# at batch 1, 4 and 8, batch 4 on 2 concurrent CUDA streams, and the small config at batch 4.
# Results go to $OUT (when set) as gpu_bench.jsonl.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$here/../.."
prefix="$(python3 -c 'import torch; print(torch.utils.cmake_prefix_path)')"
build="${TMPDIR:-/tmp}/i2p-gpu-build"
cmake -S "$here" -B "$build" -G Ninja -DCMAKE_PREFIX_PATH="$prefix" -DEIGEN_INCLUDE_DIR="$repo/.eigen" >/dev/null
cmake --build "$build" -j "$(nproc)"
out="${OUT:-$build}/gpu_bench.jsonl"
: >"$out"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee -a "$out"
for b in 1 4 8; do "$build/i2p-model-bench" --preset paper --device cuda --batch "$b" --iterations 10 --threads 8 | tee -a "$out"; done
"$build/i2p-model-bench" --preset paper --device cuda --batch 4 --iterations 10 --threads 8 --streams 2 | tee -a "$out"
"$build/i2p-model-bench" --preset small --device cuda --batch 4 --iterations 10 --threads 8 | tee -a "$out"
