#!/usr/bin/env bash
# `make bench`: heavy measurements, kept out of the tests. For now: the harness' own overhead per sample
# (sample preparation + engine call) for the reference engines on the shared KITTI frames.
set -euo pipefail
build="${1:-build}"
kitti="${2:-../shared/data/kitti}"
eval_bin="$build/tools/i2p-eval"
[[ -d "$kitti/training/velodyne" ]] || { echo "bench: no KITTI frames at $kitti" >&2; exit 1; }
for engine in oracle identity; do
  start=$(date +%s.%N)
  "$eval_bin" --no-progress --engine "$engine" --data kitti --root "$kitti" --perturbations 50 --seed 7 --threads 1 \
    --json "$build/bench_$engine.json"
  end=$(date +%s.%N)
  awk -v s="$start" -v e="$end" -v n=200 'BEGIN { printf "wall time %.2f s for %d samples: %.1f ms per sample incl. preparation\n", e - s, n, 1000 * (e - s) / n }'
done
