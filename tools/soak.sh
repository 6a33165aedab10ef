#!/usr/bin/env bash
# tools/soak.sh MINUTES [BUILD_DIR]: one i2p-server (TLS, bearer tokens, the geometric engine) under steady
# mixed load on loopback for MINUTES: valid registrations (i2p-client bench, open loop, unary and streams),
# depth-prior uploads,
# and malformed calls (an unknown engine, an oversize request id, a wrong token, plaintext to the TLS port).
# Every 10 s it samples the server's RSS and open file descriptors; at the end it prints them over time, the
# answers by status code (from /metrics) and the verdict: RSS growth after the first quarter < 5 %, no fd
# growth, no error code other than the malformed calls' own. Writes out/soak/soak.csv and its picture
# out/soak/soak.png (i2p-promplot --csv). Exit 0 when the verdict holds.
set -euo pipefail
minutes="${1:?usage: tools/soak.sh MINUTES [BUILD_DIR]}"
build="${2:-build}"
server="$build/server/i2p-server"
client="$build/client/i2p-client"
[ -x "$server" ] && [ -x "$client" ] || { echo "soak: build first (make build)" >&2; exit 2; }
out=out/soak
rm -rf "$out"; mkdir -p "$out"
work="$(mktemp -d)"
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; wait 2>/dev/null || true; rm -rf "$work"; }
trap cleanup EXIT

tools/dev-certs.sh "$work/certs" >/dev/null
token="soak-$(head -c 18 /dev/urandom | od -An -tx1 | tr -d ' \n')"
echo "soak $token" > "$work/tokens"
echo "$token" > "$work/token"
"$server" --listen 127.0.0.1:0 --metrics-listen 127.0.0.1:0 --tls-cert "$work/certs/server.pem" \
  --tls-key "$work/certs/server.key" --auth-tokens "$work/tokens" --drain-grace-s 0 --lanes 1 \
  --depth-cache-mb 64 >"$out/server.log" 2>&1 &
spid=$!
pids+=("$spid")
for _ in $(seq 600); do grep -q "health SERVING" "$out/server.log" && break; sleep 0.1; done
port=$(sed -n 's/.*serving i2p.v1.Registration on port \([0-9]*\).*/\1/p' "$out/server.log")
mport=$(sed -n 's/.*metrics on .* (port \([0-9]*\)).*/\1/p' "$out/server.log")
[ -n "$port" ] || { cat "$out/server.log"; exit 1; }
tls=(--server "localhost:$port" --tls-ca "$work/certs/ca.pem" --token-file "$work/token" --timeout-ms 20000)
seconds=$((minutes * 60))
end=$(( $(date +%s) + seconds ))

# Valid load: 4 calls/s of the geometric engine, Poisson arrivals (about half of one core).
"$client" bench "${tls[@]}" --count 8 --concurrency 4 --rps 3 --arrival poisson --duration "$seconds" \
  --json "$out/bench.json" >"$out/bench.txt" 2>&1 &
pids+=($!)
# The same over streams: 2 callers, 1 call/s, frames of one RegisterStream each.
"$client" bench "${tls[@]}" --count 8 --seed 11 --concurrency 2 --rps 1 --duration "$seconds" --stream \
  >"$out/bench_stream.txt" 2>&1 &
pids+=($!)
# Uploads and malformed calls, one every second or so each.
(
  i=0
  while [ "$(date +%s)" -lt "$end" ]; do
    i=$((i + 1))
    "$client" put-depth "${tls[@]}" --key "soak-$((i % 8))" --synthetic $((i % 8)) --seed 7 >/dev/null 2>&1 || true
    "$client" register "${tls[@]}" --synthetic 0 --seed 7 --engine "no-such-engine-$i" >/dev/null 2>&1 || true
    "$client" register --server "localhost:$port" --tls-ca "$work/certs/ca.pem" --timeout-ms 5000 \
      --synthetic 0 --seed 7 >/dev/null 2>&1 || true                          # no token: UNAUTHENTICATED
    I2P_TOKEN="not-the-token-0123456789" "$client" info --server "localhost:$port" \
      --tls-ca "$work/certs/ca.pem" >/dev/null 2>&1 || true                   # wrong token
    "$client" health --server "127.0.0.1:$port" --timeout-ms 1000 >/dev/null 2>&1 || true  # plaintext to TLS
    sleep 1
  done
) &
pids+=($!)

echo "t_s,rss_mib,open_fds" >"$out/soak.csv"
t0=$(date +%s)
while [ "$(date +%s)" -lt "$end" ]; do
  rss=$(awk '/VmRSS/ {print $2 / 1024}' "/proc/$spid/status")
  fds=$(ls "/proc/$spid/fd" | wc -l)
  echo "$(( $(date +%s) - t0 )),$rss,$fds" >>"$out/soak.csv"
  sleep 10
done
wait "${pids[1]}" || true
metrics_now() {  # /metrics over plain HTTP (bash's /dev/tcp: no curl needed)
  exec 3<>"/dev/tcp/127.0.0.1/$mport"
  printf 'GET /metrics HTTP/1.0\r\nHost: localhost\r\n\r\n' >&3
  cat <&3
  exec 3>&-
}
metrics=$(metrics_now || true)
kill -TERM "$spid"
wait "$spid" || true

echo "== RSS and open fds over time (out/soak/soak.csv)"
column -s, -t "$out/soak.csv" | awk 'NR == 1 || NR % 6 == 2'
echo "== answers by method and code"
echo "$metrics" | grep '^i2p_requests_total' | sed 's/^i2p_requests_total//' | sort
echo "== load"
for f in bench bench_stream; do echo "-- $f"; grep -E "calls|latency|errors" "$out/$f.txt" | head -n 6 || true; done
if [ -x "$build/tools/i2p-promplot" ]; then
  "$build/tools/i2p-promplot" --csv "$out/soak.csv" --title "tools/soak.sh $minutes: i2p-server RSS and open files" \
    --out "$out/soak.png" || true
fi
# Warm-up: the first quarter of the run, at least 60 s (the caches fill, the allocator settles).
samples=$(( $(wc -l <"$out/soak.csv") - 1 ))
warm=$(( samples / 4 > 6 ? samples / 4 : 6 ))
awk -F, -v q="$(( warm + 2 ))" '
  NR == 1 { next }
  NR == q { rss0 = $2; fd0 = $3 }
  { rss = $2; fd = $3; if (NR >= q && $2 > peak) peak = $2 }
  END {
    growth = rss0 > 0 ? (rss - rss0) / rss0 * 100 : 0
    printf "RSS after the warm-up %.1f MiB, at the end %.1f MiB (%+.1f %%), peak %.1f; fds %d -> %d\n",
           rss0, rss, growth, peak, fd0, fd
    exit (growth < 5 && fd <= fd0 + 2) ? 0 : 1
  }' "$out/soak.csv" && verdict=0 || verdict=1
unexpected=$(echo "$metrics" | grep '^i2p_requests_total' | grep -v -E 'code="(OK|NOT_FOUND|UNAUTHENTICATED)"' || true)
if [ -n "$unexpected" ]; then echo "unexpected codes:"; echo "$unexpected"; verdict=1; fi
[ $verdict -eq 0 ] && echo "soak: PASSED" || echo "soak: FAILED"
exit $verdict
