#!/usr/bin/env bash
# Connections: what 5,000 silent TCP connections cost the server and whether
# they are closed after the header read timeout; then 500 clients dribbling a
# request head one byte a second while one normal client keeps asking
# GET /healthz. Numbers go to docs/BENCHMARKS.md ("Connections and memory").
#
#   benches/connections.sh                  # builds target/release/culdesac, then measures it
#   benches/connections.sh path/to/culdesac # measures that binary (e.g. an older build)
#
# Environment: IDLE (5000 silent connections), DRIBBLERS (500),
# HEADER_MS (the server's --header-read-timeout-ms, 10000), SERVE_ARGS
# (extra `serve` flags; default `--max-connections 8192` so that all 5,000
# are accepted). Clients spread over 127.0.0.2, 127.0.0.3, … (250 each) to
# stay under the default per-address cap of 256. For an older binary without
# these flags, set HEADER_MS= and SERVE_ARGS= (empty).
# Raises `ulimit -n` to its hard limit. Needs python3 (Linux).
set -euo pipefail
cd "$(dirname "$0")/.."

IDLE=${IDLE:-5000}
DRIBBLERS=${DRIBBLERS:-500}
HEADER_MS=${HEADER_MS-10000}
SERVE_ARGS=${SERVE_ARGS---max-connections 8192}

if [ $# -ge 1 ]; then
    BIN=$1
else
    cargo build --release --locked
    BIN=target/release/culdesac
fi
ulimit -n "$(ulimit -Hn)"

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

FLAGS=()
[ -z "$HEADER_MS" ] || FLAGS+=(--header-read-timeout-ms "$HEADER_MS")
# shellcheck disable=SC2086 # SERVE_ARGS is a list of flags
"$BIN" serve --listen 127.0.0.1:0 --database "$DIR/conn.db" "${FLAGS[@]}" $SERVE_ARGS \
    >"$DIR/stdout" 2>"$DIR/server.log" &
SERVER=$!
for _ in $(seq 1 200); do
    grep -q '^listening on ' "$DIR/stdout" 2>/dev/null && break
    sleep 0.1
done
ADDR=$(sed -n 's/^listening on //p' "$DIR/stdout")
[ -n "$ADDR" ] || { echo "the server did not start:" >&2; cat "$DIR/server.log" >&2; exit 1; }

echo "binary:      $BIN"
echo "machine:     $(nproc) CPUs, $(sed -n 's/^model name\s*: //p' /proc/cpuinfo | head -1)"
echo "flags:       ${FLAGS[*]} $SERVE_ARGS"

cat >"$DIR/load.py" <<'PY'
import asyncio, os, socket, statistics, sys, time

host, port = sys.argv[1].rsplit(":", 1)
port = int(port)
pid, idle_n, dribblers_n = int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
header_s = float(sys.argv[5]) / 1000 if sys.argv[5] else None
wait_s = (header_s or 60) * 2 + 5

def rss_mb():
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024

def fds():
    return len(os.listdir(f"/proc/{pid}/fd"))

async def open_from(i):
    sock = socket.socket()
    sock.setblocking(False)
    sock.bind((f"127.0.0.{2 + i // 250}", 0))
    await asyncio.get_running_loop().sock_connect(sock, (host, port))
    return sock, time.monotonic()

async def wait_closed(opened, dribble=False):
    """Seconds from the connect until the server closes it (None: still open
    wait_s after the connect)."""
    sock, start = opened
    loop = asyncio.get_running_loop()
    if dribble:
        await loop.sock_sendall(sock, b"GET /healthz HTTP/1.1\r\nhost: x\r\n")
    while time.monotonic() - start < wait_s:
        try:
            if dribble:
                await loop.sock_sendall(sock, b"x")
            data = await asyncio.wait_for(loop.sock_recv(sock, 1024), 1.0)
            if not data:
                return time.monotonic() - start
        except asyncio.TimeoutError:
            continue
        except OSError:
            return time.monotonic() - start
    return None

def summary(name, closed):
    done = [c for c in closed if c is not None]
    text = f"{name}: {len(done)}/{len(closed)} closed by the server"
    if done:
        text += f" {min(done):.1f}–{max(done):.1f} s after their connect"
    print(text)

async def idle():
    base_rss, base_fds = rss_mb(), fds()
    socks = await asyncio.gather(*(open_from(i) for i in range(idle_n)))
    await asyncio.sleep(1)
    print(f"silent connections: {idle_n}")
    print(f"  server RSS before {base_rss:.1f} MB, with them open {rss_mb():.1f} MB; "
          f"server fds {base_fds} -> {fds()}")
    closed = await asyncio.gather(*(wait_closed(s) for s in socks))
    summary("  silent", closed)
    print(f"  after: server RSS {rss_mb():.1f} MB, fds {fds()}")
    for s, _ in socks:
        s.close()

async def get_healthz():
    reader, writer = await asyncio.open_connection(host, port)
    writer.write(b"GET /healthz HTTP/1.1\r\nhost: x\r\nconnection: close\r\n\r\n")
    await writer.drain()
    data = await reader.read()
    writer.close()
    return data.startswith(b"HTTP/1.1 200")

async def dribble():
    socks = await asyncio.gather(*(open_from(i) for i in range(dribblers_n)))
    print(f"dribbling clients: {dribblers_n} (a head byte a second)")
    tasks = asyncio.gather(*(wait_closed(s, dribble=True) for s in socks))
    asked, latencies, end = 0, [], time.monotonic() + (header_s or 20) + 5
    while time.monotonic() < end:
        asked += 1
        t = time.monotonic()
        try:
            if await asyncio.wait_for(get_healthz(), 10):
                latencies.append((time.monotonic() - t) * 1000)
        except (asyncio.TimeoutError, OSError):
            pass
        await asyncio.sleep(0.1)
    text = f"  a normal client meanwhile: {len(latencies)}/{asked} GET /healthz answered 200"
    if latencies:
        text += (f", latency median {statistics.median(latencies):.1f} ms, "
                 f"max {max(latencies):.1f} ms")
    print(text)
    summary("  dribbling", await tasks)
    for s, _ in socks:
        s.close()

asyncio.run(idle())
asyncio.run(dribble())
PY
python3 "$DIR/load.py" "$ADDR" "$SERVER" "$IDLE" "$DRIBBLERS" "$HEADER_MS"
