#!/usr/bin/env bash
# Memory of trajectory reads: store one episode of ~1,000,000 samples, then
# 16 concurrent GETs of its trajectory in each of the three formats (JSON,
# NDJSON, SSE), and report the server's peak RSS above idle for each round.
# Numbers go to docs/BENCHMARKS.md ("Connections and memory").
#
#   benches/trajectory_memory.sh                  # builds target/release/culdesac, then measures it
#   benches/trajectory_memory.sh path/to/culdesac # measures that binary
#
# Environment: SERVE_ARGS (extra `serve` flags; default a --max-stored-samples
# that keeps all 1,000,001 samples), CLIENTS (16), LIMIT_MB (150: the
# script fails when a round peaks higher above idle).
# Peak RSS is the kernel's VmHWM, reset before each round by writing 5 to
# /proc/PID/clear_refs; idle is VmRSS once the episode is stored, before the
# first round. Needs curl and python3 (Linux).
set -euo pipefail
cd "$(dirname "$0")/.."

CLIENTS=${CLIENTS:-16}
LIMIT_MB=${LIMIT_MB:-150}
SERVE_ARGS=${SERVE_ARGS---max-stored-samples 1000001}

if [ $# -ge 1 ]; then
    BIN=$1
else
    cargo build --release --locked
    BIN=target/release/culdesac
fi

DIR=$(mktemp -d)
SERVER=
# shellcheck disable=SC2329 # called by the EXIT trap
cleanup() {
    if [ -n "$SERVER" ]; then
        kill "$SERVER" 2>/dev/null || true
        wait "$SERVER" 2>/dev/null || true
    fi
    rm -rf "$DIR"
}
trap cleanup EXIT

# shellcheck disable=SC2086 # SERVE_ARGS is a list of flags
"$BIN" serve --listen 127.0.0.1:0 --database "$DIR/memory.db" $SERVE_ARGS \
    >"$DIR/stdout" 2>"$DIR/server.log" &
SERVER=$!
for _ in $(seq 1 200); do
    grep -q '^listening on ' "$DIR/stdout" 2>/dev/null && break
    sleep 0.1
done
ADDR=$(sed -n 's/^listening on //p' "$DIR/stdout")
[ -n "$ADDR" ] || { echo "the server did not start:" >&2; cat "$DIR/server.log" >&2; exit 1; }
BASE="http://$ADDR"

json() { python3 -c "import json,sys; print(json.load(sys.stdin)$1)"; }
kib() { sed -n "s/^$1:\s*\([0-9]*\) kB/\1/p" "/proc/$SERVER/status"; }

# A goal out of reach and an obstacle out of the way: the robot drives for
# max_steps and every step is stored.
BODY='{"scenario":{"world":{"obstacles":[{"type":"circle","center":[-50,-50],"radius":1}]},"start":{"x":0,"y":0,"theta":0.785},"goal":{"x":9999,"y":9999}},"max_steps":1000000}'
START=$(date +%s)
EP=$(curl -sf -X POST "$BASE/v1/episodes" -H 'content-type: application/json' -d "$BODY" | json '["id"]')
STATUS=queued
for _ in $(seq 1 3000); do
    STATUS=$(curl -sf "$BASE/v1/episodes/$EP" | json '["status"]')
    case $STATUS in completed | failed | cancelled) break ;; esac
    sleep 0.2
done
[ "$STATUS" = completed ] || { echo "episode $EP is $STATUS" >&2; exit 1; }
SAMPLES=$(curl -sf "$BASE/v1/episodes/$EP" | json '["samples"]')
echo "episode:     $EP, $SAMPLES samples, stored in $(($(date +%s) - START)) s"

TRAJ="$BASE/v1/episodes/$EP/trajectory"
sleep 1
IDLE=$(kib VmRSS)
echo "binary:      $BIN"
echo "machine:     $(nproc) CPUs, $(sed -n 's/^model name\s*: //p' /proc/cpuinfo | head -1)"
echo "idle RSS:    $((IDLE / 1024)) MB (after storing the episode)"
FAILED=0
for FORMAT in application/json application/x-ndjson text/event-stream; do
    echo 5 >"/proc/$SERVER/clear_refs"
    T0=$(date +%s.%N)
    PIDS=()
    for i in $(seq 1 "$CLIENTS"); do
        curl -sf -H "accept: $FORMAT" -o /dev/null -w '%{size_download}\n' "$TRAJ" >"$DIR/size.$i" &
        PIDS+=($!)
    done
    for pid in "${PIDS[@]}"; do wait "$pid"; done
    T1=$(date +%s.%N)
    PEAK=$(kib VmHWM)
    BYTES=$(cat "$DIR"/size.* | sort -u)
    [ "$(echo "$BYTES" | wc -l)" = 1 ] || { echo "the $CLIENTS answers differ in size: $BYTES" >&2; exit 1; }
    ABOVE=$(((PEAK - IDLE) / 1024))
    python3 -c "print(f'{\"$FORMAT\":22} $CLIENTS x {$BYTES / 1e6:7.1f} MB in {$T1 - $T0:5.1f} s, peak RSS {$PEAK / 1024:6.0f} MB = {$ABOVE:4d} MB above idle')"
    if [ "$ABOVE" -gt "$LIMIT_MB" ]; then
        echo "  over the $LIMIT_MB MB limit" >&2
        FAILED=1
    fi
    rm -f "$DIR"/size.*
    sleep 1
done
exit "$FAILED"
