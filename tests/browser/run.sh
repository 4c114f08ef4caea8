#!/bin/sh
# The viewer in a real browser: builds the binary, starts `culdesac serve` on its own
# temporary database and a free port, installs the pinned playwright-core and axe-core
# (npm ci) and runs run.mjs against it. Needs Debian's chromium at /usr/bin/chromium
# (`apt-get install -y chromium`). Screenshots go to the temporary folder it prints.
#
#   sh tests/browser/run.sh            # from the repository root
set -eu
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
cd "$root"
cargo build --release --locked --bin culdesac
(cd "$here" && npm ci --no-audit --no-fund --loglevel=error)
work=$(mktemp -d "${TMPDIR:-/tmp}/culdesac-browser.XXXXXX")
port=$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
target/release/culdesac serve --listen "127.0.0.1:$port" --database "$work/browser.db" \
  >"$work/server.log" 2>&1 &
server=$!
trap 'kill "$server" 2>/dev/null || true' EXIT
for _ in $(seq 1 150); do
  target/release/culdesac healthcheck --url "http://127.0.0.1:$port/readyz" 2>/dev/null && break
  sleep 0.2
done
echo "screenshots and the server log: $work"
if ! node "$here/run.mjs" "http://127.0.0.1:$port" "$work"; then
  echo "--- server log (tail) ---"; tail -40 "$work/server.log"; exit 1
fi
