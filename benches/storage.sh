#!/usr/bin/env bash
# What the database keeps. Numbers go to docs/BENCHMARKS.md ("Storage").
#
# Part `cap`: issue 11's 1,000,000-step episode (one 192-byte POST) on a
# server with the default cap on stored samples and on one whose cap stores
# every sample (as before the cap), then how long a retention pass takes to
# delete each.
#
# Part `mix` (issue 17): the soak's mix — every built-in world × every
# built-in controller × seeds 1..SEEDS (default 2), default step limit —
# on a fresh database, then the database's growth (the file after a
# checkpoint, minus the fresh file) divided by the samples stored. With
# PG=postgres://user@host:port it runs on a fresh PostgreSQL database
# there instead (created and dropped by the script) and measures
# pg_database_size, and pg_total_relation_size of the chunks' table.
#
#   benches/storage.sh                   # builds target/release/culdesac, runs both parts
#   benches/storage.sh path/to/culdesac  # measures that binary
#   PART=mix benches/storage.sh BIN      # one part (cap or mix)
#   PART=mix PG=postgres://root@127.0.0.1:5432 benches/storage.sh BIN
#
# Needs curl, python3 and sqlite3 (the CLI reads the stored sizes and ages
# the finished episodes by two days; the server's own retention deletes
# them), and psql for PG. Everything lives in a temporary directory, removed
# at the end.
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

PART=${PART:-all}
SEEDS=${SEEDS:-2}
PG=${PG:-}

mix() {
    local db size0 size1 database pgdb=""
    if [ -n "$PG" ]; then
        pgdb="storage_mix_$$"
        psql -q "$PG/postgres" -c "CREATE DATABASE $pgdb"
        database="$PG/$pgdb"
        size() { psql -Atq "$PG/$pgdb" -c "SELECT pg_database_size(current_database())"; }
        sql() { psql -Atq -F ' ' "$PG/$pgdb" -c "$1"; }
        hex2="upper(substr(encode(bytes, 'hex'), 1, 2))"
    else
        db="$DIR/mix.db"
        database="$db"
        size() {
            sqlite3 "$db" "PRAGMA wal_checkpoint(TRUNCATE);" >/dev/null
            stat -c %s "$db"
        }
        sql() { sqlite3 -separator ' ' "$db" "$1"; }
        hex2="substr(hex(bytes), 1, 2)"
    fi
    # The fresh database: migrations, no rows.
    start_server "$database" "$DIR/mix-0.log"
    stop_server
    size0=$(size)
    start_server "$database" "$DIR/mix.log" --episode-queue 100000
    start=$(date +%s.%N)
    python3 - "$URL" "$SEEDS" <<'PY'
import json, sys, time, urllib.error, urllib.request
url, seeds = sys.argv[1], int(sys.argv[2])
def get(path):
    with urllib.request.urlopen(url + path) as r:
        return json.load(r)
# src/builtin.rs NAMES and nav::ControllerKind::ALL: the built-in ids.
worlds = ["open", "corner", "u", "loop", "recursive-u", "snail", "dead-end", "convex-concave", "long-wall"]
controllers = ["genetic_fuzzy", "pure_fuzzy", "heading_only", "binary_grades", "zhu_yang", "bug2", "bug1", "xu_tso"]
ids = []
for world in worlds:
    for controller in controllers:
        for seed in range(1, seeds + 1):
            body = json.dumps({"scenario_id": world, "controller_id": controller, "seed": seed}).encode()
            req = urllib.request.Request(url + "/v1/episodes", body, {"content-type": "application/json"})
            with urllib.request.urlopen(req) as r:
                ids.append(json.load(r)["id"])
print(f"mix: {len(worlds)} worlds x {len(controllers)} controllers x {seeds} seeds = {len(ids)} episodes")
for id in ids:
    while get(f"/v1/episodes/{id}")["status"] in ("queued", "running"):
        time.sleep(0.5)
PY
    end=$(date +%s.%N)
    stop_server
    size1=$(size)
    read -r episodes samples bytes <<<"$(sql "SELECT COUNT(*), SUM(sample_count), SUM(byte_count) FROM trajectories")"
    printf 'mix: %s episodes, %s samples stored, %.1f s to complete\n' "$episodes" "$samples" \
        "$(python3 -c "print($end - $start)")"
    printf 'mix: trajectory bytes %s (%.2f per sample); database %s -> %s bytes: %.2f bytes of growth per sample\n' \
        "$bytes" "$(python3 -c "print($bytes / $samples)")" "$size0" "$size1" \
        "$(python3 -c "print(($size1 - $size0) / $samples)")"
    echo "mix: chunks by first byte (7B '{' = NDJSON text, 01 = columns, 02 = compressed text):"
    sql "SELECT $hex2, COUNT(*), SUM(sample_count), SUM(length(bytes)) FROM trajectory_chunks GROUP BY 1" |
        sed 's/^/mix:   /'
    if [ -n "$pgdb" ]; then
        printf "mix: pg_total_relation_size('trajectory_chunks') %s (%.2f per sample)\n" \
            "$(sql "SELECT pg_total_relation_size('trajectory_chunks')")" \
            "$(sql "SELECT pg_total_relation_size('trajectory_chunks')::float8 / $samples")"
        psql -q "$PG/postgres" -c "DROP DATABASE $pgdb WITH (FORCE)"
    fi
}

case $PART in
all | mix) mix ;;
cap) ;;
*) echo "PART is cap, mix or all, not $PART" >&2; exit 2 ;;
esac
[ "$PART" = mix ] && exit 0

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
