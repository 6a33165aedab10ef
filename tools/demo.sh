#!/usr/bin/env bash
# `make demo`: the main job end to end on what this machine has. Until the gRPC service lands, that is the
# evaluation protocol on the shared KITTI frames (or, without them, on generated synthetic scenes): the
# weights-free `geometric` engine, then the oracle engine (proves the pipeline and the metrics) and the
# identity engine (what no registration at all scores), each printing the paper's table row.
set -euo pipefail
build="${1:-build}"
kitti="${2:-../shared/data/kitti}"
eval_bin="$build/tools/i2p-eval"

if [[ -d "$kitti/training/velodyne" ]]; then
  echo "== KITTI frames in $kitti: 4 frames x 25 perturbations, simulated UniDepth-like prior =="
  for engine in geometric oracle identity; do
    "$eval_bin" --engine "$engine" --data kitti --root "$kitti" --perturbations 25 --seed 7 --threads 2
  done
else
  echo "== no KITTI frames at $kitti: 20 synthetic scenes (seed 7), simulated UniDepth-like prior =="
  for engine in geometric oracle identity; do
    "$eval_bin" --engine "$engine" --data synthetic --count 20 --seed 7 --threads 2
  done
fi
echo
echo "oracle must read RTE 0, RRE 0, Acc 100; identity shows what an unregistered pose scores."
echo "The pcl-fpfh baseline and the learned dpa engine arrive with their issues; see README 'Not there yet'."
