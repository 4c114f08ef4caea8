#!/usr/bin/env bash
# What counting every request costs: GET /healthz req/s of two builds,
# alternated ROUNDS times, and GET /metrics req/s and size of the second.
#
#   scripts/metrics_overhead.sh BEFORE_BINARY AFTER_BINARY
#
# Each run is a fresh `culdesac serve` on a free port and a fresh database;
# wrk -t2 -c32 for DURATION (default 10s). Needs wrk and curl.
set -euo pipefail
before=${1:?usage: scripts/metrics_overhead.sh BEFORE_BINARY AFTER_BINARY}
after=${2:?usage: scripts/metrics_overhead.sh BEFORE_BINARY AFTER_BINARY}
DURATION=${DURATION:-10s}
ROUNDS=${ROUNDS:-2}
run() { # binary label
  local d pid addr rps
  d=$(mktemp -d)
  "$1" serve --listen 127.0.0.1:0 --database "$d/db" >"$d/out" 2>"$d/err" &
  pid=$!
  for _ in $(seq 50); do [ -s "$d/out" ] && break; sleep 0.1; done
  addr=$(head -1 "$d/out" | cut -d' ' -f3)
  sleep 0.5
  rps=$(wrk -t2 -c32 -d"$DURATION" "http://$addr/healthz" | awk '/Requests\/sec/ {print $2}')
  echo "$2 /healthz req/s $rps (load $(cut -d' ' -f1 /proc/loadavg))"
  if [ "$2" = after ]; then
    rps=$(wrk -t2 -c32 -d"$DURATION" "http://$addr/metrics" | awk '/Requests\/sec/ {print $2}')
    echo "$2 /metrics req/s $rps, $(curl -s "http://$addr/metrics" | wc -c) bytes"
  fi
  kill "$pid"; wait "$pid" || true; rm -rf "$d"
}
for _ in $(seq "$ROUNDS"); do
  run "$before" before
  run "$after" after
done
