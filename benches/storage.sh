#!/usr/bin/env bash
# What one 192-byte POST stores: issue 11's 1,000,000-step episode on a server
# with the default cap on stored samples and on one whose cap stores every
# sample (as before the cap), then how long a retention pass takes to delete
# each. Numbers go to docs/BENCHMARKS.md ("Storage").
#
#   benches/storage.sh                  # builds target/release/culdesac, then measures it
#   benches/storage.sh path/to/culdesac # measures that binary
#
# Needs curl, python3 and sqlite3 (the CLI reads the stored sizes and ages
# the finished episodes by two days; the server's own retention deletes
# them). Everything lives in a temporary directory, removed at the end.
set -euo pipefail
cd "$(dirname "$0")/.."

if [ $# -ge 1 ]; then
    BIN=$1
else
    cargo build --release --locked --bin culdesac
    BIN=target/release/culdesac
fi

DIR=$(mktemp -d)
SERVER=
stop_server() {
    if [ -n "$SERVER" ]; then
        kill "$SERVER" 2>/dev/null || true
        wait "$SERVER" 2>/dev/null || true
        SERVER=
    fi
}
trap 'stop_server; rm -rf "$DIR"' EXIT

PORT=$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
URL="http://127.0.0.1:$PORT"
BODY='{"scenario":{"world":{"obstacles":[{"type":"circle","center":[-50,-50],"radius":1}]},"start":{"x":0,"y":0,"theta":0.785},"goal":{"x":9999,"y":9999}},"max_steps":1000000}'

start_server() { # DB LOG ARGS...
    local db=$1 log=$2
    shift 2
    "$BIN" serve --listen "127.0.0.1:$PORT" --database "$db" "$@" >"$log" 2>&1 &
    SERVER=$!
    for _ in $(seq 1 150); do
        "$BIN" healthcheck --url "$URL/readyz" >/dev/null 2>&1 && return
        sleep 0.2
    done
    echo "the server did not start:"; cat "$log"; exit 1
}

field() { python3 -c "import json,sys; print(json.load(sys.stdin)$1)"; }

for cap in 100000 2000000; do
    db="$DIR/cap-$cap.db"
    start_server "$db" "$DIR/cap-$cap.log" --max-stored-samples "$cap"
    start=$(date +%s.%N)
    id=$(curl -sf -H 'content-type: application/json' -d "$BODY" "$URL/v1/episodes" | field '["id"]')
    while :; do
        episode=$(curl -sf "$URL/v1/episodes/$id")
        status=$(echo "$episode" | field '["status"]')
        [ "$status" = queued ] || [ "$status" = running ] || break
        sleep 0.5
    done
    end=$(date +%s.%N)
    stop_server
    samples=$(echo "$episode" | field '["samples"]')
    every=$(echo "$episode" | field '["stored_every"]')
    bytes=$(sqlite3 "$db" "SELECT byte_count FROM trajectories WHERE job_id = '$id'")
    file=$(stat -c %s "$db")
    printf 'cap %s: %s, %s samples stored (stored_every %s), %s trajectory bytes, database %s bytes, %.1f s to complete\n' \
        "$cap" "$status" "$samples" "$every" "$bytes" "$file" "$(python3 -c "print($end - $start)")"

    sqlite3 "$db" "UPDATE jobs SET finished_at = strftime('%Y-%m-%dT%H:%M:%fZ', 'now', '-2 days')"
    start_server "$db" "$DIR/retention-$cap.log" --retention-days 1
    for _ in $(seq 1 600); do
        grep -q 'retention deleted' "$DIR/retention-$cap.log" && break
        sleep 0.1
    done
    stop_server
    grep -o 'deleted=[0-9]*.*elapsed_ms=[0-9]*' "$DIR/retention-$cap.log" | sed "s/^/cap $cap: retention pass: /"
    left=$(sqlite3 "$db" "SELECT COUNT(*) FROM trajectory_chunks")
    echo "cap $cap: chunks left: $left"
done
