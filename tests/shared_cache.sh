#!/usr/bin/env bash
# Two i2p-server processes share depth priors through a real Redis (Debian's redis-server, started here on a
# free loopback port): a map uploaded through A is a cache hit on B. Then Redis is killed mid-run: uploads and
# requests keep working from the local caches, A logs one warning and counts the failures in its metrics.
set -euo pipefail
SERVER=$1
CLIENT=$2
if ! command -v redis-server >/dev/null; then
  echo "SKIP: redis-server is not installed (Debian package redis-server; make deps installs it)"
  exit 0
fi
WORK=$(mktemp -d)
PIDS=()
trap 'for p in "${PIDS[@]}"; do kill -9 "$p" 2>/dev/null || true; done; [ -n "${KEEP:-}" ] || rm -rf "$WORK"' EXIT
fail() { echo "FAIL: $*"; for f in "$WORK"/*.log; do echo "--- $f"; tail -n 20 "$f"; done; exit 1; }

free_port() {
  local p
  for _ in $(seq 50); do
    p=$((20000 + RANDOM % 40000))
    (exec 3<>"/dev/tcp/127.0.0.1/$p") 2>/dev/null || { echo "$p"; return; }
  done
  return 1
}
metrics() {  # port -> /metrics text
  exec 3<>"/dev/tcp/127.0.0.1/$1"
  printf 'GET /metrics HTTP/1.0\r\nHost: localhost\r\n\r\n' >&3
  cat <&3
  exec 3>&-
}
start_server() {  # name
  "$SERVER" --listen 127.0.0.1:0 --metrics-listen 127.0.0.1:0 --engine identity --no-warm-up \
    --depth-cache "redis://127.0.0.1:$RPORT" >"$WORK/$1.log" 2>&1 &
  PIDS+=($!)
  for _ in $(seq 300); do grep -q "health SERVING" "$WORK/$1.log" && return; sleep 0.1; done
  fail "server $1 did not start"
}
port_of() { sed -n 's/.*serving i2p.v1.Registration on port \([0-9]*\).*/\1/p' "$WORK/$1.log"; }
mport_of() { sed -n 's/.*metrics on .* (port \([0-9]*\)).*/\1/p' "$WORK/$1.log"; }

# A random free port can be taken between the check and Redis binding it: try a few.
for attempt in 1 2 3; do
  RPORT=$(free_port)
  redis-server --port "$RPORT" --bind 127.0.0.1 --save '' --appendonly no >"$WORK/redis.log" 2>&1 &
  RPID=$!
  PIDS+=($RPID)
  for _ in $(seq 100); do
    grep -q "Ready to accept connections" "$WORK/redis.log" && break
    kill -0 $RPID 2>/dev/null || break
    sleep 0.1
  done
  grep -q "Ready to accept connections" "$WORK/redis.log" && break
done
grep -q "Ready to accept connections" "$WORK/redis.log" || fail "redis-server did not start"
start_server a
start_server b
A=127.0.0.1:$(port_of a)
B=127.0.0.1:$(port_of b)
grep -q "depth-cache='redis://127.0.0.1:$RPORT'" "$WORK/a.log" || fail "the shared tier is not in the logged configuration"

# Put through A, hit on B.
"$CLIENT" put-depth --server "$A" --key shared-1 --synthetic 0 --seed 7 || fail "put-depth through A"
"$CLIENT" register --server "$B" --synthetic 0 --seed 7 --depth-key shared-1 >"$WORK/b1.txt" || fail "register on B"
grep -q "depth prior from cache" "$WORK/b1.txt" || fail "B did not find A's map in the shared tier: $(head -1 "$WORK/b1.txt")"
metrics "$(mport_of b)" >"$WORK/b_metrics.txt"
grep -q '^i2p_depth_cache_remote_lookups_total{result="hit"} 1$' "$WORK/b_metrics.txt" || fail "B's shared-tier hit not counted"
grep -q '^i2p_depth_cache_remote_up 1' "$WORK/b_metrics.txt" || fail "B reports the shared tier down"

# Redis goes away: everything keeps working locally, with a warning and a metric.
kill -9 $RPID
wait $RPID 2>/dev/null || true
"$CLIENT" put-depth --server "$A" --key shared-2 --synthetic 1 --seed 7 || fail "put-depth through A without Redis"
"$CLIENT" register --server "$A" --synthetic 1 --seed 7 --depth-key shared-2 >"$WORK/a2.txt" || fail "register on A without Redis"
grep -q "depth prior from cache" "$WORK/a2.txt" || fail "A lost its local copy"
"$CLIENT" register --server "$B" --synthetic 0 --seed 7 --depth-key shared-1 >"$WORK/b2.txt" || fail "register on B without Redis"
"$CLIENT" bench --server "$A" --server "$B" --engine identity --count 2 --concurrency 4 --requests 20 >"$WORK/bench.txt" \
  || fail "bench over both replicas without Redis: $(cat "$WORK/bench.txt")"
grep -q "failed on" "$WORK/a.log" || fail "A logged no warning about the shared tier"
[ "$(grep -c 'failed on' "$WORK/a.log")" -eq 1 ] || fail "the warning should appear once per outage"
metrics "$(mport_of a)" >"$WORK/a_metrics.txt"
grep -q '^i2p_depth_cache_remote_up 0' "$WORK/a_metrics.txt" || fail "A does not report the shared tier down"
ERR=$(sed -n 's/^i2p_depth_cache_remote_errors_total \([0-9.e+]*\)/\1/p' "$WORK/a_metrics.txt")
awk -v e="$ERR" 'BEGIN { exit !(e >= 1) }' || fail "A counted no shared-tier errors ($ERR)"
# Unknown keys during the outage answer NOT_FOUND at once (local miss, store skipped or failing), still one warning.
for i in 1 2 3; do
  set +e
  "$CLIENT" register --server "$A" --synthetic 0 --seed 7 --depth-key "absent-$i" --timeout-ms 3000 2>"$WORK/nf.txt" >/dev/null
  RC=$?
  set -e
  [ $RC -eq 3 ] && grep -q NOT_FOUND "$WORK/nf.txt" || fail "unknown key during the outage: $(cat "$WORK/nf.txt")"
  sleep 0.6
done
[ "$(grep -c 'failed on' "$WORK/a.log")" -eq 1 ] || fail "more than one warning for one outage"
# Redis back on the same port: after the back-off A reconnects, says so, and writes through again.
redis-server --port "$RPORT" --bind 127.0.0.1 --save '' --appendonly no >"$WORK/redis2.log" 2>&1 &
PIDS+=($!)
for _ in $(seq 100); do grep -q "Ready to accept connections" "$WORK/redis2.log" && break; sleep 0.1; done
grep -q "Ready to accept connections" "$WORK/redis2.log" || fail "redis-server did not restart on port $RPORT"
sleep 1.2
"$CLIENT" put-depth --server "$A" --key shared-3 --synthetic 2 --seed 7 >/dev/null || fail "put-depth after Redis came back"
grep -q "reachable again" "$WORK/a.log" || fail "A did not report the shared tier back"
"$CLIENT" register --server "$B" --synthetic 2 --seed 7 --depth-key shared-3 >"$WORK/b3.txt" || fail "register on B after Redis came back"
grep -q "depth prior from cache" "$WORK/b3.txt" || fail "B did not find shared-3 through the restarted Redis"
# One channel over both replicas (what a headless Service's DNS name gives): calls spread round-robin.
before_a=$(metrics "$(mport_of a)" | sed -n 's/^i2p_requests_total{caller="anonymous",code="OK",method="Register"} \([0-9]*\).*/\1/p')
before_b=$(metrics "$(mport_of b)" | sed -n 's/^i2p_requests_total{caller="anonymous",code="OK",method="Register"} \([0-9]*\).*/\1/p')
"$CLIENT" bench --server "ipv4:$A,$B" --engine identity --count 2 --concurrency 2 --warmup 20 --requests 60 >/dev/null \
  || fail "bench over an ipv4: target with both replicas"
after_a=$(metrics "$(mport_of a)" | sed -n 's/^i2p_requests_total{caller="anonymous",code="OK",method="Register"} \([0-9]*\).*/\1/p')
after_b=$(metrics "$(mport_of b)" | sed -n 's/^i2p_requests_total{caller="anonymous",code="OK",method="Register"} \([0-9]*\).*/\1/p')
[ $((after_a - before_a)) -ge 5 ] && [ $((after_b - before_b)) -ge 5 ] \
  || fail "round robin: A got $((after_a - before_a)), B $((after_b - before_b)) of 80 calls"
echo "shared cache: OK (hit on B through Redis; after Redis died: local service, 1 warning, $ERR errors counted)"
