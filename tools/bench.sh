#!/usr/bin/env bash
# `make bench`: the heavy measurements, kept out of the tests. Every registration engine of this build on the
# issue's benchmark sets, one thread each (latency is per pair on one core), side by side:
#   synthetic --seed 7 --count 200 at the default and the poor simulated prior, and the shared KITTI frames
#   x 50 perturbations with the simulated prior from the LiDAR (when ../shared/data/kitti exists), there also by the
#   other prior models (geometric only); and nuScenes:
#   a synthetic devkit layout (i2p-synth --layout nuscenes --count 100 --seed 2027, a seed nothing was tuned on)
#   x 2 perturbations, with its npy prior and with the prior simulated from the LiDAR, each at 10 sweeps and 1, and
#   the prior from the LiDAR by each of the other prior models (--prior-model tilt-haze, lowres, dilated).
# Prints the table rows, the confident flag's rates, the pcl-fpfh / geometric latency ratio and, as a reference for
# the machine's speed during each row, the geometric engine's global-search stage median (a fixed cost).
# Then the serving overhead: i2p-server --engine identity against i2p-null-server (same API, answers at once)
# under the same i2p-client bench load at KITTI-protocol payloads, concurrency 16; prints the throughput ratio,
# and the same server with TLS and a bearer token (development certificates) beside it: TLS's cost.
# Then the DPA-I2P network (`make bench-model`): parameters and weight size beside the paper's 179.93 MB, CPU
# latency per pair at batch 1 and 4 and peak resident memory, for the paper and the small config (random
# protocol-sized inputs; one process per measurement); with DPA_CHECKPOINT=FILE also the dpa engine's row on a
# held-out synthetic set beside identity.
# Then a two-minute soak (tools/soak.sh 2): RSS, open files and answers by code under mixed load.
# Then the robustness table (`make bench-robustness`): every scene family x prior model x level, held-out seed.
# The third argument picks a part: all (default), engines, nuscenes, robustness, serving (`make bench-serving`),
# model or soak. BENCH_ENGINES="geometric" leaves the pcl-fpfh rows out; ROBUSTNESS_SET="name=value ..." runs the
# robustness table with geometric settings changed (to measure a stage before it becomes a default), and
# ROBUSTNESS_SEED=S on another seed than 2027; ROBUSTNESS_FOLIAGE_M=D on scans that see D m into foliage
# (i2p-eval --lidar-foliage-m).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${1:-build}"
kitti="${2:-../shared/data/kitti}"
part="${3:-all}"
eval_bin="$build/tools/i2p-eval"
out="$build/bench"
mkdir -p "$out"
read -r -a compared <<< "${BENCH_ENGINES:-geometric pcl-fpfh}"
engines=("${compared[@]}")

# i2p-eval's CSV columns are read by their header names (col["success"] is the column's number).
csv_header='NR == 1 { for (i = 1; i <= NF; i++) col[$i] = i; next }'

flag_rates() {  # CSV -> "failures flagged X %, successes flagged Y %"
  awk -F, "$csv_header"' { if ($col["success"] == 0) { f++; if ($col["confident"] == 0) ff++ } else { s++; if ($col["confident"] == 0) sf++ } }
           END { printf "confident flag: %d/%d failures flagged (%.1f %%), %d/%d successes flagged (%.1f %%)\n",
                 ff, f, f ? 100 * ff / f : 0, sf, s, s ? 100 * sf / s : 0 }' "$1"
}

# CSV, stage -> the stage's median (ms). The geometric engine's global search costs the same on every sample
# (fixed-size FFTs), so its median tells how fast this machine ran during the row: 13.3-13.5 ms in a quiet
# stretch of the 2-core dev VM, up to 20 ms in a slow one, where every latency rises alike.
stage_median() {
  awk -F, -v st="$2" "$csv_header"' { n = split($col["stages_us"], kv, ";"); for (i = 1; i <= n; i++) { split(kv[i], p, "="); if (p[1] == st) print p[2] / 1000 } }' "$1" |
    sort -n | awk -v st="$2" '{ v[++m] = $1 } END { if (m) printf "machine speed reference: %s stage median %.1f ms\n", st, (m % 2) ? v[(m + 1) / 2] : (v[m / 2] + v[m / 2 + 1]) / 2 }'
}

run() {  # name, then i2p-eval arguments
  local name="$1"; shift
  for engine in "${engines[@]}"; do
    echo "== $name: $engine"
    "$eval_bin" --no-progress --engine "$engine" --threads 1 "$@" \
      --json "$out/${name}_$engine.json" --csv "$out/${name}_$engine.csv" | tail -n 2
    flag_rates "$out/${name}_$engine.csv"
    if [[ $engine == geometric ]]; then stage_median "$out/${name}_$engine.csv" global_search; fi
  done
  [[ " ${engines[*]} " == *" pcl-fpfh "* ]] || return 0
  awk -v a="$out/${name}_geometric.json" -v b="$out/${name}_pcl-fpfh.json" 'BEGIN {
      while ((getline l < a) > 0) if (l ~ /latency_ms_median/) { gsub(/[^0-9.]/, "", l); ga = l }
      while ((getline l < b) > 0) if (l ~ /latency_ms_median/) { gsub(/[^0-9.]/, "", l); gb = l }
      printf "latency ratio pcl-fpfh / geometric (median): %.1fx\n", gb / ga }'
}

start_and_port() {  # log file, then the command; prints the gRPC port once it listens
  local log="$1"; shift
  "$@" >"$log" 2>&1 &
  echo $! >"$log.pid"
  for _ in $(seq 600); do
    local p
    p=$(sed -n 's/.*serving i2p.v1.Registration on port \([0-9]*\).*/\1/p; s/.*i2p-null-server listening on port \([0-9]*\).*/\1/p' "$log")
    if [[ -n "$p" ]]; then echo "$p"; return; fi
    sleep 0.1
  done
  echo "bench: $1 did not start; see $log" >&2
  exit 1
}

json_number() { sed -n "s/.*\"$2\": \([0-9.e+-]*\).*/\1/p" "$1" | head -n 1; }

# CPU time (user + system, ms) a process has used so far, from /proc/PID/stat (fields 14 and 15, after the
# parenthesised command name).
cpu_ms() { awk -v hz="$(getconf CLK_TCK)" '{ sub(/.*\) /, ""); print ($12 + $13) * 1000 / hz }' "/proc/$1/stat"; }

# The robustness table (issue 23): the geometric engine on every scene family x every prior model, at the
# default and the poor level, --count 100 on --seed 2027 (held out: the defaults were fitted on --seed 4242 and
# KITTI --seed 5; README "Not there yet" says which on which). Two threads: the table is about accuracy and
# the flag, not latency.
robustness() {  # ROBUSTNESS_SET="name=value ...": engine settings changed; ROBUSTNESS_SEED: another seed;
  # ROBUSTNESS_FOLIAGE_M: porous foliage in the scans
  local seed="${ROBUSTNESS_SEED:-2027}" foliage="${ROBUSTNESS_FOLIAGE_M:-0}" count=100 extra=()
  if [[ -n ${ROBUSTNESS_SET:-} ]]; then
    for kv in $ROBUSTNESS_SET; do extra+=(--set "$kv"); done
    echo "with --set $ROBUSTNESS_SET"
  fi
  echo "seed $seed, foliage $foliage m"
  echo "| family | prior model | level | n | Acc % | RTE m | RRE deg | confident % | confidently wrong % | successes not confident % | not confident by reason |"
  echo "|---|---|---|---|---|---|---|---|---|---|---|"
  for family in urban highway rural suburban corridor; do
    for model in layered tilt-haze lowres dilated; do
      for level in default poor; do
        local name="robust_${family}_${model}_${level}"
        "$eval_bin" --no-progress --engine geometric --threads 2 --data synthetic --scene "$family" \
          --prior-model "$model" --prior-level "$level" --count "$count" --seed "$seed" \
          --lidar-foliage-m "$foliage" "${extra[@]}" \
          --json "$out/$name.json" --csv "$out/$name.csv" > /dev/null
        local reasons
        reasons=$(awk -F, "$csv_header"' $col["confident"] == 0 { r[$col["uncertain_reason"]]++ }
                   END { for (k in r) printf "%s %d, ", k, r[k] }' "$out/$name.csv" | sed 's/, $//')
        printf "| %s | %s | %s | %s | %.1f | %.3f | %.2f | %.1f | %.1f | %.1f | %s |\n" "$family" "$model" "$level" \
          "$(json_number "$out/$name.json" n)" "$(json_number "$out/$name.json" acc_percent)" \
          "$(json_number "$out/$name.json" rte_mean_m)" "$(json_number "$out/$name.json" rre_mean_deg)" \
          "$(json_number "$out/$name.json" confident_percent)" \
          "$(json_number "$out/$name.json" confidently_wrong_percent)" \
          "$(json_number "$out/$name.json" successes_not_confident_percent)" "${reasons:-none}"
      done
    done
  done
  robustness_totals "$out"/robust_*_*_*.csv
}

# The table's totals by level (with the share of the confident poses that are right), and the default-level
# cells whose confidently wrong share is over the target.
robustness_totals() {  # the table's CSVs (robust_FAMILY_MODEL_LEVEL.csv)
  awk -F, '
    FNR == 1 { for (i = 1; i <= NF; i++) col[$i] = i; n = split(FILENAME, p, "/"); split(p[n], c, "_")
               level = c[4]; sub(/\.csv$/, "", level); cell = c[2] " " c[3]; next }
    { t[level]++; conf[level] += $col["confident"] == 1
      if ($col["success"] == 1) { ok[level]++; if ($col["confident"] == 0) snc[level]++ }
      else if ($col["confident"] == 1) { cw[level]++; if (level == "default") cwc[cell]++ }
      if (level == "default") nc[cell]++ }
    END { for (l in t) printf "1|totals, %s level: %d of %d correct, %d confidently wrong (%.2f %%), %d successes not confident; %d confident, %.2f %% of them right\n",
                               l, ok[l], t[l], cw[l], 100 * cw[l] / t[l], snc[l], conf[l], conf[l] ? 100 * (conf[l] - cw[l]) / conf[l] : 0
          for (k in cwc) if (cwc[k] / nc[k] > 0.005) printf "2|default level, confidently wrong over 0.5 %%: %s %.0f %%\n", k, 100 * cwc[k] / nc[k] }' "$@" \
    | LC_ALL=C sort | cut -d'|' -f2-  # awk's arrays have no order: totals first, then the cells, each sorted
}

serving() {
  local client="$build/client/i2p-client"
  local certs="$out/serving_certs" p_server p_null p_tls
  "$root/tools/dev-certs.sh" "$certs" >/dev/null
  echo "bench bench-token-0123456789abcdef" > "$certs/tokens"
  echo "bench-token-0123456789abcdef" > "$certs/token"
  p_server=$(start_and_port "$out/serving_server.log" "$build/server/i2p-server" --listen 127.0.0.1:0 \
    --metrics-listen 127.0.0.1:0 --engine identity --lanes 1 --prepare-workers 2)
  p_tls=$(start_and_port "$out/serving_tls.log" "$build/server/i2p-server" --listen 127.0.0.1:0 \
    --metrics-listen 127.0.0.1:0 --engine identity --lanes 1 --prepare-workers 2 \
    --tls-cert "$certs/server.pem" --tls-key "$certs/server.key" --auth-tokens "$certs/tokens")
  p_null=$(start_and_port "$out/serving_null.log" "$build/bench/i2p-null-server" --listen 127.0.0.1:0)
  local warmup=100
  local load=(--data synthetic --seed 7 --count 8 --concurrency 16 --duration 10 --warmup "$warmup")
  # Alternate the three servers, twice each, so drift on this shared machine hits them alike.
  declare -A sum=([null]=0 [server]=0 [tls]=0) cpu=([null]=0 [server]=0 [tls]=0) n_calls=([null]=0 [server]=0 [tls]=0)
  for round in 1 2; do
    for who in null server tls; do
      local target=(--server "127.0.0.1:$p_server") pid_file="$out/serving_${who}.log.pid"
      [[ $who == null ]] && target=(--server "127.0.0.1:$p_null")
      [[ $who == tls ]] && target=(--server "localhost:$p_tls" --tls-ca "$certs/ca.pem" --token-file "$certs/token")
      local pid cpu0 cpu1 rps calls
      pid=$(cat "$pid_file")
      cpu0=$(cpu_ms "$pid")
      "$client" bench "${target[@]}" "${load[@]}" --json "$out/serving_${who}_$round.json" \
        >"$out/serving_${who}_$round.txt" 2>/dev/null
      cpu1=$(cpu_ms "$pid")
      rps=$(json_number "$out/serving_${who}_$round.json" throughput_rps)
      calls=$(json_number "$out/serving_${who}_$round.json" requests)
      # The server's CPU per call includes the warm-up's calls and the client's connection set-up.
      awk -v w="$who" -v r="$round" -v x="$rps" -v p="$(json_number "$out/serving_${who}_$round.json" p50)" \
        -v c="$(awk -v a="$cpu0" -v b="$cpu1" -v n="$calls" -v wu="$warmup" 'BEGIN { printf "%.3f", (b - a) / (n + wu) }')" \
        'BEGIN { printf "== serving overhead, round %s, %s: %.1f calls/s (p50 %.2f ms), server CPU %.3f ms a call\n", r, w, x, p, c }'
      sum[$who]=$(awk -v a="${sum[$who]}" -v b="$rps" 'BEGIN { print a + b }')
      cpu[$who]=$(awk -v a="${cpu[$who]}" -v b="$cpu0" -v e="$cpu1" 'BEGIN { print a + e - b }')
      n_calls[$who]=$(awk -v a="${n_calls[$who]}" -v b="$calls" -v wu="$warmup" 'BEGIN { print a + b + wu }')
    done
  done
  cat "$out/serving_server_2.txt"
  kill -TERM "$(cat "$out/serving_server.log.pid")" "$(cat "$out/serving_tls.log.pid")" "$(cat "$out/serving_null.log.pid")"
  wait 2>/dev/null || true
  awk -v s="${sum[server]}" -v n="${sum[null]}" -v t="${sum[tls]}" 'BEGIN {
    printf "serving overhead: i2p-server --engine identity %.1f calls/s vs i2p-null-server %.1f calls/s: throughput ratio %.3f (target >= 0.95)\n",
           s / 2, n / 2, s / n
    printf "TLS + bearer token: %.1f calls/s, %.2f of plaintext i2p-server (%.2f of i2p-null-server)\n", t / 2, t / s, t / n }'
  awk -v cs="${cpu[server]}" -v ns="${n_calls[server]}" -v cn="${cpu[null]}" -v nn="${n_calls[null]}" \
    -v ct="${cpu[tls]}" -v nt="${n_calls[tls]}" 'BEGIN {
    printf "server CPU per call (user + system): i2p-server %.3f ms, i2p-null-server %.3f ms (ratio %.2f), TLS + token %.3f ms\n",
           cs / ns, cn / nn, (cn / nn) / (cs / ns), ct / nt }'
}

model() {
  local bench_bin="$build/bench/i2p-model-bench"
  for preset in small paper; do
    for batch in 1 4; do
      echo "== model $preset, batch $batch, 2 threads"
      local iterations=3
      [[ $preset == paper ]] && iterations=2  # about 25 s a pair on 2 cores
      "$bench_bin" --preset "$preset" --batch "$batch" --threads 2 --iterations "$iterations" | tee "$out/model_${preset}_b$batch.json"
    done
  done
  awk 'BEGIN { printf "paper: DPA-I2P 179.93 MB of weights, 36.81 ms per pair (RTX 4090, batch 4)\n" }'
  if [[ -n "${DPA_CHECKPOINT:-}" ]]; then
    for engine in dpa identity; do
      echo "== held-out synthetic (--seed 1000 --count 24): $engine"
      "$eval_bin" --no-progress --engine "$engine" --checkpoint "$DPA_CHECKPOINT" --data synthetic --seed 1000 --count 24 \
        --batch 4 --json "$out/dpa_val_$engine.json" --csv "$out/dpa_val_$engine.csv" | tail -n 1
    done
  fi
}

if [[ $part == all || $part == engines ]]; then
  run synthetic_default --data synthetic --seed 7 --count 200
  run synthetic_poor --data synthetic --seed 7 --count 200 --prior-level poor
  if [[ -d "$kitti/training/velodyne" ]]; then
    run kitti --data kitti --root "$kitti" --perturbations 50 --seed 7
    engines=(geometric)  # the other prior models (docs/data-and-protocol.md, "Prior models"; dilated held out from every fit)
    for model in tilt-haze lowres dilated; do
      run "kitti_$model" --data kitti --root "$kitti" --perturbations 50 --seed 7 --prior-model "$model"
    done
    engines=("${compared[@]}")
  else
    echo "bench: no KITTI frames at $kitti; the KITTI row is skipped"
  fi
fi
if [[ $part == all || $part == engines || $part == nuscenes ]]; then
  nus="$out/nuscenes_synthetic"
  if [[ ! -f "$nus/v1.0-mini/sample.json" ]]; then
    "$build/tools/i2p-synth" --layout nuscenes --out "$nus" --count 100 --seed 2027 --threads 2 2>/dev/null
  fi
  run nuscenes_npy_10sweeps --data nuscenes --root "$nus" --prior npy --perturbations 2 --seed 7
  engines=(geometric)  # pcl-fpfh is slow on these clouds: it runs on the first row only
  run nuscenes_npy_1sweep --data nuscenes --root "$nus" --prior npy --perturbations 2 --seed 7 --sweeps 1
  run nuscenes_lidarprior_10sweeps --data nuscenes --root "$nus" --prior simulated --perturbations 2 --seed 7
  run nuscenes_lidarprior_1sweep --data nuscenes --root "$nus" --prior simulated --perturbations 2 --seed 7 --sweeps 1
  for model in tilt-haze lowres dilated; do
    run "nuscenes_lidarprior_${model}_10sweeps" --data nuscenes --root "$nus" --prior simulated --prior-model "$model" \
      --perturbations 2 --seed 7
  done
  engines=("${compared[@]}")
  echo "paper, nuScenes: DPA-I2P RTE 0.54 m, RRE 1.92 deg, Acc 92.02 %; RayI2P 0.39 m / 1.48 deg / 96.61 %; GraphI2P Acc 99.48 %"
fi
if [[ $part == all || $part == robustness ]]; then
  robustness
fi
if [[ $part == all || $part == serving ]]; then
  serving
fi
if [[ $part == all || $part == model ]]; then
  model
fi
if [[ $part == all || $part == soak ]]; then
  # Two minutes of mixed load on a TLS + token server (tools/soak.sh; the long run is `tools/soak.sh 30`).
  "$(dirname "${BASH_SOURCE[0]}")/soak.sh" 2 "$build"
fi
echo "per-sample CSV and JSON summaries in $out"
