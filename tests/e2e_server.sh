#!/usr/bin/env bash
# End to end: i2p-server as a process, driven by i2p-client as a user would (health, info, register with an
# overlay, an error, a short bench), its /metrics read over HTTP, then SIGTERM: it must drain and exit 0.
set -euo pipefail
SERVER=$1
CLIENT=$2
WORK=$(mktemp -d)
trap 'kill -9 $PID 2>/dev/null || true; rm -rf "$WORK"' EXIT
fail() { echo "FAIL: $*"; echo "--- server log"; cat "$WORK/server.log"; exit 1; }

# final_candidates=3 is the default: the override must be logged with the effective settings, poses unchanged.
"$SERVER" --listen 127.0.0.1:0 --metrics-listen 127.0.0.1:0 --max-batch 4 --geometric-setting final_candidates=3 \
  >"$WORK/server.log" 2>&1 &
PID=$!
for _ in $(seq 600); do
  grep -q "health SERVING" "$WORK/server.log" && break
  kill -0 $PID 2>/dev/null || fail "the server exited during start-up"
  sleep 0.1
done
PORT=$(sed -n 's/.*serving i2p.v1.Registration on port \([0-9]*\).*/\1/p' "$WORK/server.log")
MPORT=$(sed -n 's/.*metrics on .* (port \([0-9]*\)).*/\1/p' "$WORK/server.log")
[ -n "$PORT" ] && [ -n "$MPORT" ] || fail "no ports in the start-up log"
grep -q "configuration: listen=127.0.0.1:0 .*max-batch=4" "$WORK/server.log" || fail "effective configuration not logged"
grep -q "geometric engine settings (effective, 1 overridden): .*final_candidates = 3;" "$WORK/server.log" \
  || fail "effective geometric settings not logged"
echo "server on port $PORT, metrics on $MPORT"

"$CLIENT" health --server 127.0.0.1:$PORT | tee "$WORK/health.txt"
grep -q SERVING "$WORK/health.txt" || fail "health is not SERVING"
"$CLIENT" info --server 127.0.0.1:$PORT | grep -q 'max_batch: 4' || fail "info does not report max_batch 4"

"$CLIENT" register --server 127.0.0.1:$PORT --synthetic 0 --seed 7 --overlay "$WORK/overlay.png" | tee "$WORK/register.txt"
RTE=$(sed -n 's/.*RTE \([0-9.]*\) m.*/\1/p' "$WORK/register.txt")
[ -n "$RTE" ] || fail "register printed no RTE"
awk -v r="$RTE" 'BEGIN { exit !(r < 1.0) }' || fail "RTE $RTE m on synthetic scene 0 (geometric engine)"
[ -s "$WORK/overlay.png" ] || fail "no overlay written"
grep -q 'confident yes (prior agreement 0\.[0-9]*)' "$WORK/register.txt" || fail "register printed no prior agreement"

set +e
"$CLIENT" register --server 127.0.0.1:$PORT --synthetic 0 --seed 7 --engine nope 2>"$WORK/err.txt"
RC=$?
set -e
[ $RC -eq 3 ] || fail "an unknown engine should exit 3, got $RC"
grep -q "NOT_FOUND: engine 'nope'" "$WORK/err.txt" || fail "unexpected error text: $(cat "$WORK/err.txt")"
set +e
"$CLIENT" register --server 127.0.0.1:$PORT --synthetic 0 --scanner-origin 0,0,-0.27 2>"$WORK/err2.txt"
RC=$?
set -e
[ $RC -ne 0 ] || fail "--scanner-origin with a protocol sample should be refused"
grep -q "scanner-origin applies to --image" "$WORK/err2.txt" || fail "unexpected error text: $(cat "$WORK/err2.txt")"

"$CLIENT" bench --server 127.0.0.1:$PORT --engine identity --count 2 --concurrency 4 --requests 40 --warmup 4 \
  --json "$WORK/bench.json" --csv "$WORK/bench.csv" | tee "$WORK/bench.txt"
grep -q '"requests": 40' "$WORK/bench.json" || fail "bench JSON: requests != 40"
grep -q '"ok": 40' "$WORK/bench.json" || fail "bench JSON: ok != 40"
[ "$(wc -l <"$WORK/bench.csv")" -eq 41 ] || fail "bench CSV: expected 40 rows"

# /metrics over plain HTTP (bash's /dev/tcp: no curl needed).
exec 3<>/dev/tcp/127.0.0.1/$MPORT
printf 'GET /metrics HTTP/1.0\r\nHost: localhost\r\n\r\n' >&3
cat <&3 >"$WORK/metrics.txt"
exec 3>&-
grep -q 'i2p_requests_total{caller="anonymous",code="OK",method="Register"}' "$WORK/metrics.txt" || fail "no OK Register counter"
grep -q 'i2p_requests_total{caller="anonymous",code="NOT_FOUND",method="Register"} 1' "$WORK/metrics.txt" || fail "NOT_FOUND not counted"
grep -q '^i2p_batch_size_count' "$WORK/metrics.txt" || fail "no batch size histogram"
grep -q 'i2p_results_total{confident="true",engine="geometric"} 1' "$WORK/metrics.txt" || fail "geometric result not counted"
grep -q '^process_resident_memory_bytes' "$WORK/metrics.txt" || fail "no resident memory"

kill -TERM $PID
for _ in $(seq 300); do kill -0 $PID 2>/dev/null || break; sleep 0.1; done
kill -0 $PID 2>/dev/null && fail "still running 30 s after SIGTERM"
wait $PID
RC=$?
[ $RC -eq 0 ] || fail "exit status $RC after SIGTERM"
grep -q "drained; exiting" "$WORK/server.log" || fail "no drain message"
# Settings for an engine that is not served are refused, not ignored.
set +e
"$SERVER" --listen 127.0.0.1:0 --engine identity --geometric-setting final_candidates=2 >"$WORK/refused.log" 2>&1
RC=$?
set -e
[ $RC -eq 2 ] || { cat "$WORK/refused.log"; fail "--geometric-setting without the geometric engine should exit 2, got $RC"; }
grep -q "geometric engine is not served" "$WORK/refused.log" || { cat "$WORK/refused.log"; fail "unexpected refusal text"; }
echo "e2e: OK"
