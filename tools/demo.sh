#!/usr/bin/env bash
# `make demo`: the service end to end on embedded defaults. Starts i2p-server (geometric engine, in-process
# depth cache, metrics on a local port), checks its health, registers a synthetic scene (and a shared KITTI
# frame when ../shared/data/kitti exists) with i2p-client, printing the pose, its error and an overlay picture,
# runs a short load test, shows a few metrics, and stops the server with SIGTERM (it drains and exits 0).
set -euo pipefail
build="${1:-build}"
kitti="${2:-../shared/data/kitti}"
server="$build/server/i2p-server"
client="$build/client/i2p-client"
out="$build/demo"
mkdir -p "$out"

"$server" --listen 127.0.0.1:0 --metrics-listen 127.0.0.1:0 --drain-grace-s 1 >"$out/server.log" 2>&1 &
pid=$!
trap 'kill -9 $pid 2>/dev/null || true' EXIT
echo "== starting i2p-server (log: $out/server.log)"
for _ in $(seq 600); do
  grep -q "health SERVING" "$out/server.log" && break
  kill -0 $pid 2>/dev/null || { cat "$out/server.log"; exit 1; }
  sleep 0.1
done
port=$(sed -n 's/.*serving i2p.v1.Registration on port \([0-9]*\).*/\1/p' "$out/server.log")
mport=$(sed -n 's/.*metrics on .* (port \([0-9]*\)).*/\1/p' "$out/server.log")
grep "configuration:" "$out/server.log" | sed 's/.*configuration: /effective configuration: /'
"$client" health --server "127.0.0.1:$port"

echo
echo "== register: synthetic scene 0 (seed 7), perturbed by the protocol, simulated UniDepth-like prior"
"$client" register --server "127.0.0.1:$port" --synthetic 0 --seed 7 --overlay "$out/synthetic_overlay.png"
if [[ -d "$kitti/training/velodyne" ]]; then
  frame=$(ls "$kitti/training/velodyne" | head -n 1)
  frame="${frame%.bin}"
  echo
  echo "== register: KITTI frame $frame from $kitti (perturbation seed 7, simulated prior from the LiDAR)"
  "$client" register --server "127.0.0.1:$port" --kitti-root "$kitti" --frame "$frame" --perturb-seed 7 \
    --overlay "$out/kitti_overlay.png"
fi

echo
echo "== bench: 8 synthetic scenes, concurrency 4, 24 calls (geometric engine, one lane on this machine)"
"$client" bench --server "127.0.0.1:$port" --count 8 --seed 7 --concurrency 4 --requests 24 --warmup 4 \
  --json "$out/bench.json"

echo
echo "== a few of the server's metrics (http://127.0.0.1:$mport/metrics)"
exec 3<>"/dev/tcp/127.0.0.1/$mport"
printf 'GET /metrics HTTP/1.0\r\nHost: localhost\r\n\r\n' >&3
grep -E '^(i2p_requests_total|i2p_batch_size_(sum|count)|i2p_depth_cache_lookups_total|i2p_results_total|i2p_prior_pixel_noise_(sum|count)|process_resident_memory_bytes)' <&3 || true
exec 3>&-

echo
echo "== SIGTERM: drain and exit"
kill -TERM $pid
wait $pid
trap - EXIT
tail -n 2 "$out/server.log"
echo "overlays: $out/*_overlay.png (estimate above, ground truth below)"
