#!/usr/bin/env bash
# The store's share of the SQLite path, through the HTTP service: submit N
# short episodes (each: admission, claim, chunk appends, completion), wait
# until all completed, then list them all page by page. Run it on two
# binaries to compare backends' code paths on SQLite (issue 13 put the pool
# behind an enum). Numbers go to docs/BENCHMARKS.md ("Store path").
#
#   benches/store_path.sh                  # builds target/release/culdesac, then measures it
#   benches/store_path.sh path/to/culdesac # measures that binary (e.g. main's)
#   DATABASE=postgres://root@127.0.0.1:5432/x benches/store_path.sh  # on PostgreSQL
#
# Environment: N (default 300 episodes), MAX_STEPS (500). Needs curl and python3.
set -euo pipefail
cd "$(dirname "$0")/.."

N=${N:-300}
MAX_STEPS=${MAX_STEPS:-500}
if [ $# -ge 1 ]; then
    BIN=$1
else
    cargo build --release --locked --bin culdesac
    BIN=target/release/culdesac
fi
DIR=$(mktemp -d)
DATABASE=${DATABASE:-$DIR/bench.db}
port=$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
"$BIN" serve --listen "127.0.0.1:$port" --database "$DATABASE" --episode-queue 100000 \
    --quota-active-jobs 0 >"$DIR/server.log" 2>&1 &
server=$!
trap 'kill "$server" 2>/dev/null || true; rm -rf "$DIR"' EXIT
for _ in $(seq 1 150); do curl -fs "http://127.0.0.1:$port/readyz" >/dev/null && break; sleep 0.2; done
python3 - "$port" "$N" "$MAX_STEPS" <<'PY'
import json, sys, time, urllib.request
port, n, max_steps = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
base = f"http://127.0.0.1:{port}"
def call(method, path, body=None):
    data = json.dumps(body).encode() if body is not None else None
    req = urllib.request.Request(base + path, data=data, method=method,
                                 headers={"content-type": "application/json"})
    with urllib.request.urlopen(req) as r:
        return json.load(r)
start = time.perf_counter()
ids = [call("POST", "/v1/episodes", {"scenario_id": "u", "seed": i, "max_steps": max_steps})["id"]
       for i in range(n)]
submitted = time.perf_counter()
pending = set(ids)
while pending:
    for i in list(pending):
        if call("GET", f"/v1/episodes/{i}")["status"] in ("completed", "failed", "cancelled"):
            pending.discard(i)
    time.sleep(0.05)
done = time.perf_counter()
pages, cursor, listed = 0, None, 0
t0 = time.perf_counter()
while True:
    page = call("GET", "/v1/episodes?limit=100" + (f"&cursor={cursor}" if cursor else ""))
    pages += 1; listed += len(page["items"]); cursor = page.get("next_cursor")
    if not cursor: break
t1 = time.perf_counter()
print(f"{n} episodes of <= {max_steps} steps: submitted in {submitted - start:.2f} s "
      f"({n / (submitted - start):.0f}/s), all completed after {done - start:.2f} s "
      f"({n / (done - start):.0f} episodes/s); listed {listed} in {pages} pages in {(t1 - t0) * 1000:.0f} ms")
PY
