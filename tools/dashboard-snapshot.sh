#!/usr/bin/env bash
# `make dashboard-snapshot`: a real run of the monitoring path without Docker. Starts Redis, two i2p-server
# replicas sharing it (the deployments' server.ini), Prometheus scraping both every 2 s, then about two minutes of
# varied load (steady, a burst past the queue bound, uploads by key, bad requests), and draws the Grafana
# dashboard's panels from Prometheus into docs/figures/dashboard.png with i2p-promplot.
set -euo pipefail
build="${1:-build}"
out="${2:-docs/figures/dashboard.png}"
work=$(mktemp -d)
pids=()
trap 'for p in "${pids[@]}"; do kill -TERM "$p" 2>/dev/null || true; done; sleep 1; rm -rf "$work"' EXIT
port_of() { sed -n 's/.*serving i2p.v1.Registration on port \([0-9]*\).*/\1/p' "$1"; }
mport_of() { sed -n 's/.*metrics on .* (port \([0-9]*\)).*/\1/p' "$1"; }
wait_for() { for _ in $(seq 300); do grep -q "$2" "$1" && return; sleep 0.1; done; echo "timeout: $1"; cat "$1"; exit 1; }

rport=$((20000 + RANDOM % 20000))
redis-server --port "$rport" --bind 127.0.0.1 --save '' --appendonly no >"$work/redis.log" 2>&1 &
pids+=($!)
wait_for "$work/redis.log" "Ready to accept connections"
for r in a b; do
  "$build/server/i2p-server" --config deploy/config/server.ini --listen 127.0.0.1:0 --metrics-listen 127.0.0.1:0 \
    --engine geometric --engines geometric,identity --depth-cache-mb 8 --max-queue 16 \
    --depth-cache "redis://127.0.0.1:$rport" >"$work/$r.log" 2>&1 &
  pids+=($!)
done
wait_for "$work/a.log" "health SERVING"
wait_for "$work/b.log" "health SERVING"
A=127.0.0.1:$(port_of "$work/a.log")
B=127.0.0.1:$(port_of "$work/b.log")
pport=$((40000 + RANDOM % 20000))
cat >"$work/prometheus.yml" <<YAML
global: {scrape_interval: 2s}
scrape_configs:
  - job_name: i2p-server
    static_configs: [{targets: ['127.0.0.1:$(mport_of "$work/a.log")', '127.0.0.1:$(mport_of "$work/b.log")']}]
YAML
prometheus --config.file="$work/prometheus.yml" --storage.tsdb.path="$work/tsdb" \
  --web.listen-address="127.0.0.1:$pport" >"$work/prometheus.log" 2>&1 &
pids+=($!)
wait_for "$work/prometheus.log" "Server is ready to receive web requests"
client="$build/client/i2p-client"
echo "load: steady geometric traffic over both replicas"
"$client" bench --server "$A" --server "$B" --count 8 --seed 7 --concurrency 2 --duration 35 >/dev/null 2>&1 || true
echo "load: identity engine, uploads by key, 16 callers"
"$client" bench --server "$A" --server "$B" --engine identity --count 12 --seed 3 --concurrency 16 --duration 25 \
  --depth-by-key >/dev/null 2>&1 || true
echo "load: a burst past the queue bound (UNAVAILABLE) and bad requests"
"$client" bench --server "$A" --count 8 --seed 7 --concurrency 40 --duration 15 >/dev/null 2>&1 || true
for i in $(seq 20); do "$client" register --server "$B" --synthetic 0 --engine nope >/dev/null 2>&1 || true; done
"$client" bench --server "$A" --server "$B" --count 8 --seed 7 --concurrency 4 --rps 8 --arrival poisson --duration 25 \
  >/dev/null 2>&1 || true
sleep 4
"$build/tools/i2p-promplot" --prometheus "127.0.0.1:$pport" --dashboard deploy/grafana/i2p-dashboard.json \
  --out "$out" --range-s 110 --step-s 2
