#!/usr/bin/env bash
# `make bench`: the heavy measurements, kept out of the tests. Every registration engine of this build on the
# issue's benchmark sets, one thread each (latency is per pair on one core), side by side:
#   synthetic --seed 7 --count 200 at the default and the poor simulated prior, and the shared KITTI frames
#   x 50 perturbations with the simulated prior from the LiDAR (when ../shared/data/kitti exists).
# Prints the table rows, the confident flag's rates and the pcl-fpfh / geometric latency ratio.
set -euo pipefail
build="${1:-build}"
kitti="${2:-../shared/data/kitti}"
eval_bin="$build/tools/i2p-eval"
out="$build/bench"
mkdir -p "$out"
engines=(geometric pcl-fpfh)

flag_rates() {  # CSV -> "failures flagged X %, successes flagged Y %"
  awk -F, 'NR > 1 { if ($6 == 0) { f++; if ($9 == 0) ff++ } else { s++; if ($9 == 0) sf++ } }
           END { printf "confident flag: %d/%d failures flagged (%.1f %%), %d/%d successes flagged (%.1f %%)\n",
                 ff, f, f ? 100 * ff / f : 0, sf, s, s ? 100 * sf / s : 0 }' "$1"
}

run() {  # name, then i2p-eval arguments
  local name="$1"; shift
  for engine in "${engines[@]}"; do
    echo "== $name: $engine"
    "$eval_bin" --no-progress --engine "$engine" --threads 1 "$@" \
      --json "$out/${name}_$engine.json" --csv "$out/${name}_$engine.csv" | tail -n 1
    flag_rates "$out/${name}_$engine.csv"
  done
  awk -v a="$out/${name}_geometric.json" -v b="$out/${name}_pcl-fpfh.json" 'BEGIN {
      while ((getline l < a) > 0) if (l ~ /latency_ms_median/) { gsub(/[^0-9.]/, "", l); ga = l }
      while ((getline l < b) > 0) if (l ~ /latency_ms_median/) { gsub(/[^0-9.]/, "", l); gb = l }
      printf "latency ratio pcl-fpfh / geometric (median): %.1fx\n", gb / ga }'
}

run synthetic_default --data synthetic --seed 7 --count 200
run synthetic_poor --data synthetic --seed 7 --count 200 --prior-level poor
if [[ -d "$kitti/training/velodyne" ]]; then
  run kitti --data kitti --root "$kitti" --perturbations 50 --seed 7
else
  echo "bench: no KITTI frames at $kitti; the KITTI row is skipped"
fi
echo "per-sample CSV and JSON summaries in $out"
