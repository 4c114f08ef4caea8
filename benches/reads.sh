#!/usr/bin/env bash
# Read throughput: GET of a stored completed episode against GET /healthz on
# the same server in the same run, and the size of a 5,000-sample trajectory
# served gzip against identity. Numbers go to docs/BENCHMARKS.md ("Reads").
#
#   benches/reads.sh                  # builds target/release/culdesac, then measures it
#   benches/reads.sh path/to/culdesac # measures that binary (e.g. an older build)
#
# Environment: DURATION (default 20s), CONNECTIONS (32), THREADS (2) for wrk.
# Needs curl and python3; installs wrk with apt-get when it is missing. The
# server logs to a file in a temporary directory, removed at the end.
set -euo pipefail
cd "$(dirname "$0")/.."

DURATION=${DURATION:-20s}
CONNECTIONS=${CONNECTIONS:-32}
THREADS=${THREADS:-2}

if [ $# -ge 1 ]; then
    BIN=$1
else
    cargo build --release --locked
    BIN=target/release/culdesac
fi
if ! command -v wrk >/dev/null; then
    SUDO=$([ "$(id -u)" -eq 0 ] || echo sudo)
    $SUDO apt-get install -y wrk || { $SUDO apt-get update && $SUDO apt-get install -y wrk; }
fi

DIR=$(mktemp -d)
SERVER=
cleanup() {
    if [ -n "$SERVER" ]; then
        kill "$SERVER" 2>/dev/null || true
        wait "$SERVER" 2>/dev/null || true
    fi
    rm -rf "$DIR"
}
trap cleanup EXIT

"$BIN" serve --listen 127.0.0.1:0 --database "$DIR/reads.db" >"$DIR/stdout" 2>"$DIR/server.log" &
SERVER=$!
for _ in $(seq 1 200); do
    grep -q '^listening on ' "$DIR/stdout" 2>/dev/null && break
    sleep 0.1
done
ADDR=$(sed -n 's/^listening on //p' "$DIR/stdout")
[ -n "$ADDR" ] || { echo "the server did not start:" >&2; cat "$DIR/server.log" >&2; exit 1; }
BASE="http://$ADDR"

json() { python3 -c "import json,sys; print(json.load(sys.stdin)$1)"; }

# dead-end, seed 1, stopped at 4,999 steps: 5,000 samples (a timeout).
EP=$(curl -sf -X POST "$BASE/v1/episodes" -H 'content-type: application/json' \
    -d '{"scenario_id": "dead-end", "seed": 1, "max_steps": 4999}' | json '["id"]')
STATUS=queued
for _ in $(seq 1 600); do
    STATUS=$(curl -sf "$BASE/v1/episodes/$EP" | json '["status"]')
    case $STATUS in completed | failed | cancelled) break ;; esac
    sleep 0.1
done
[ "$STATUS" = completed ] || { echo "episode $EP is $STATUS" >&2; exit 1; }
SAMPLES=$(curl -sf "$BASE/v1/episodes/$EP" | json '["samples"]')

size() { curl -sf "$@" | wc -c; }
TRAJ="$BASE/v1/episodes/$EP/trajectory"
JSON_ID=$(size "$TRAJ")
JSON_GZ=$(size -H 'accept-encoding: gzip' "$TRAJ")
ND_ID=$(size -H 'accept: application/x-ndjson' "$TRAJ")
ND_GZ=$(size -H 'accept: application/x-ndjson' -H 'accept-encoding: gzip' "$TRAJ")

rate() {
    wrk -t"$THREADS" -c"$CONNECTIONS" -d"$DURATION" "$1" | tee -a "$DIR/wrk.txt" |
        sed -n 's/^Requests\/sec: *//p'
}
curl -sf "$BASE/v1/episodes/$EP" >/dev/null # the first read fills the cache
HEALTHZ=$(rate "$BASE/healthz")
EPISODE=$(rate "$BASE/v1/episodes/$EP")
ERRORS=$(grep -c 'Non-2xx\|Socket errors' "$DIR/wrk.txt" || true)

echo "binary:      $BIN"
echo "machine:     $(nproc) CPUs, $(sed -n 's/^model name\s*: //p' /proc/cpuinfo | head -1)"
echo "wrk:         -t$THREADS -c$CONNECTIONS -d$DURATION"
echo "GET /healthz:               $HEALTHZ req/s"
echo "GET /v1/episodes/{id}:      $EPISODE req/s (completed, $SAMPLES samples)"
python3 -c "print(f'ratio episode/healthz:      {$EPISODE / $HEALTHZ:.2f}')"
cat "$DIR/wrk.txt"
[ "$ERRORS" = 0 ] || echo "wrk reported errors or non-2xx answers (above)" >&2
python3 - <<EOF
for name, identity, gz in [("JSON", $JSON_ID, $JSON_GZ), ("NDJSON", $ND_ID, $ND_GZ)]:
    print(f"trajectory {name:6} identity {identity:>9} B, gzip {gz:>8} B ({identity / gz:.1f}x smaller)")
EOF
