#!/usr/bin/env bash
# i2p-train as a user runs it: a tiny synthetic run (small preset, 2 epochs, the first coarse-only), then
# --resume for a third epoch, then the checkpoint through i2p-eval --engine dpa. Checks the files a run leaves,
# the log's phases and the evaluation's table row; and that bad arguments are refused with a message.
set -euo pipefail
train="$1"
eval_bin="$2"
synth="$3"
dir="$(mktemp -d)"
trap 'rm -rf "$dir"' EXIT

"$train" --data synthetic --count 4 --val-count 2 --epochs 2 --coarse-epochs 1 --batch 2 --out "$dir/run" --no-progress \
  >"$dir/train.log" 2>&1 || { cat "$dir/train.log"; exit 1; }
for f in config.txt epoch_001.pt epoch_002.pt last.pt last.pt.optim log.csv validation.csv loss.png; do
  [[ -s "$dir/run/$f" ]] || { echo "missing $f"; ls -l "$dir/run"; exit 1; }
done
grep -q "epoch 2 validation (2 samples)" "$dir/train.log" || { cat "$dir/train.log"; exit 1; }
# 2 steps per epoch: epoch 1 coarse-only, epoch 2 the whole network.
[[ "$(grep -c '^[0-9]*,[0-9]*,coarse,' "$dir/run/log.csv")" == 2 ]] || { cat "$dir/run/log.csv"; exit 1; }
[[ "$(grep -c '^[0-9]*,[0-9]*,full,' "$dir/run/log.csv")" == 2 ]] || { cat "$dir/run/log.csv"; exit 1; }
[[ "$(wc -l < "$dir/run/validation.csv")" == 3 ]] || { cat "$dir/run/validation.csv"; exit 1; }

"$train" --data synthetic --count 4 --val-count 2 --epochs 3 --batch 2 --out "$dir/run" --resume "$dir/run/last.pt" \
  --no-progress >"$dir/resume.log" 2>&1 || { cat "$dir/resume.log"; exit 1; }
grep -q "epoch 3 validation" "$dir/resume.log" || { cat "$dir/resume.log"; exit 1; }
if grep -q "epoch 1 validation" "$dir/resume.log"; then echo "resume started again at epoch 1"; exit 1; fi
[[ -s "$dir/run/epoch_003.pt" ]] || { echo "no epoch 3 checkpoint"; exit 1; }

"$eval_bin" --no-progress --engine dpa --checkpoint "$dir/run/last.pt" --data synthetic --count 2 --batch 2 >"$dir/eval.txt" 2>&1 \
  || { cat "$dir/eval.txt"; exit 1; }
grep -q "^| dpa | synthetic (urban) | simulated layered (default) | 2 |" "$dir/eval.txt" || { cat "$dir/eval.txt"; exit 1; }

# The hybrid: refinement trained from starts about the truth, served after the geometric engine.
"$train" --data synthetic --count 4 --val-count 2 --epochs 1 --batch 2 --external-coarse --reproj 1 --out "$dir/ext" --no-progress \
  >"$dir/ext.log" 2>&1 || { cat "$dir/ext.log"; exit 1; }
grep -q "epoch 1 validation (2 samples): start RTE .* correspondences .* px off, spread .* px" "$dir/ext.log" || { cat "$dir/ext.log"; exit 1; }
grep -q "^external_coarse = true" "$dir/ext/config.txt" || { cat "$dir/ext/config.txt"; exit 1; }
[[ "$(grep -c '^[0-9]*,[0-9]*,coarse,' "$dir/ext/log.csv")" == 0 ]] || { echo "coarse-only steps with --external-coarse"; exit 1; }
"$eval_bin" --no-progress --engine dpa --checkpoint "$dir/ext/last.pt" --data synthetic --count 2 --batch 2 --csv "$dir/ext.csv" \
  >"$dir/ext_eval.txt" 2>&1 || { cat "$dir/ext_eval.txt"; exit 1; }
grep -q "^| dpa | synthetic (urban) | simulated layered (default) | 2 |" "$dir/ext_eval.txt" || { cat "$dir/ext_eval.txt"; exit 1; }
# Resume may change what only training reads (a fine-tune from smaller starts), not the network.
printf 'init_noise_ground_m = 0.3\ninit_noise_yaw_deg = 1\n' >"$dir/fine.cfg"
"$train" --data synthetic --count 4 --val-count 2 --epochs 2 --batch 2 --resume "$dir/ext/last.pt" --config "$dir/fine.cfg" \
  --out "$dir/fine" --no-progress >"$dir/fine.log" 2>&1 || { cat "$dir/fine.log"; exit 1; }
grep -Eq "^init_noise_ground_m = 0\.(3|29999)" "$dir/fine/config.txt" || { cat "$dir/fine/config.txt"; exit 1; }
head -1 "$dir/fine/log.csv" | grep -q "^epoch,step,phase" || { echo "resumed into a new folder: log.csv without its header"; exit 1; }
grep -q "epoch 2 validation" "$dir/fine.log" || { cat "$dir/fine.log"; exit 1; }
printf 'feature_dim = 64\n' >"$dir/arch.cfg"
if "$train" --data synthetic --count 4 --epochs 3 --resume "$dir/ext/last.pt" --config "$dir/arch.cfg" --out "$dir/ext" \
  >"$dir/bad.txt" 2>&1; then echo "resume accepted an architecture change"; exit 1; fi
grep -q "feature_dim" "$dir/bad.txt" || { cat "$dir/bad.txt"; exit 1; }
if "$train" --data synthetic --count 4 --external-coarse --coarse-epochs 1 --out "$dir/x" >"$dir/bad.txt" 2>&1; then
  echo "accepted coarse-only epochs with --external-coarse"; exit 1
fi
grep -q "coarse_only_epochs" "$dir/bad.txt" || { cat "$dir/bad.txt"; exit 1; }

# nuScenes: a synthetic devkit layout, training on one scene and validating on the other, the prior from files;
# the network's input is the nuScenes crop, and the checkpoint evaluates on that layout.
"$synth" --layout nuscenes --out "$dir/nus" --count 2 --samples-per-scene 1 --seed 5 >/dev/null 2>&1
"$train" --data nuscenes --root "$dir/nus" --val-scenes scene-0001 --prior npy --epochs 1 --batch 1 --out "$dir/nusrun" \
  --no-progress >"$dir/nus.log" 2>&1 || { cat "$dir/nus.log"; exit 1; }
grep -q "1 training scene(s) (npy (uncertainty) prior, 10 sweeps)" "$dir/nus.log" || { cat "$dir/nus.log"; exit 1; }
grep -q "^image_width = 320" "$dir/nusrun/config.txt" || { cat "$dir/nusrun/config.txt"; exit 1; }
"$eval_bin" --no-progress --engine dpa --checkpoint "$dir/nusrun/last.pt" --data nuscenes --root "$dir/nus" --prior npy \
  >"$dir/nus_eval.txt" 2>&1 || { cat "$dir/nus_eval.txt"; exit 1; }
grep -q "^| dpa | nuscenes | npy (uncertainty) | 2 |" "$dir/nus_eval.txt" || { cat "$dir/nus_eval.txt"; exit 1; }
if "$train" --data nuscenes --root "$dir/nus" --scenes scene-0001 --val-scenes scene-0001 --out "$dir/x" >"$dir/bad.txt" 2>&1; then
  echo "accepted a validation scene among the training scenes"; exit 1
fi
grep -q "keep validation apart" "$dir/bad.txt" || { cat "$dir/bad.txt"; exit 1; }

# Refusals name the problem.
if "$train" --data kitti-odometry --out "$dir/x" >"$dir/bad.txt" 2>&1; then echo "accepted kitti-odometry without --root"; exit 1; fi
grep -q -- "--root" "$dir/bad.txt" || { cat "$dir/bad.txt"; exit 1; }
if "$eval_bin" --engine dpa --data synthetic --count 1 >"$dir/bad.txt" 2>&1; then echo "dpa ran without a checkpoint"; exit 1; fi
grep -q "checkpoint" "$dir/bad.txt" || { cat "$dir/bad.txt"; exit 1; }
printf 'feature_dim = 30\n' >"$dir/bad.cfg"
if "$train" --config "$dir/bad.cfg" --out "$dir/x" >"$dir/bad.txt" 2>&1; then echo "accepted a bad config"; exit 1; fi
grep -q "feature_dim" "$dir/bad.txt" || { cat "$dir/bad.txt"; exit 1; }
echo "train e2e: ok"
