#!/usr/bin/env bash
# Generates a Python client and TypeScript types from openapi/openapi.json and
# runs both against a running server:
#
#   clients/run.sh http://127.0.0.1:8080      (or CULDESAC_URL=... clients/run.sh)
#
# Installs the pinned tools (clients/python/requirements.txt into a throwaway
# venv; clients/typescript/package-lock.json with `npm ci`), generates into
# throwaway or gitignored paths, type-checks, and runs. Every stage runs even
# when an earlier one failed, so one report shows everything; the exit status
# is non-zero if any failed.
set -euo pipefail
cd "$(dirname "$0")/.."
url=${1:-${CULDESAC_URL:?usage: clients/run.sh URL}}

tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
failed=()
stage() { printf -- '--- %s (at %d s)\n' "$1" "$SECONDS"; }

stage "python: install the pinned generator (clients/python/requirements.txt)"
python3 -m venv "$tmp/venv"
"$tmp/venv/bin/python" -m pip install --quiet --disable-pip-version-check -r clients/python/requirements.txt

stage "python: generate the client"
"$tmp/venv/bin/openapi-python-client" generate --path openapi/openapi.json --meta none \
  --output-path "$tmp/python/culdesac_client" >"$tmp/generate.log" 2>&1 ||
  { cat "$tmp/generate.log"; exit 1; }
# It omits the two image/svg+xml responses (the plots, fetched through its
# httpx client instead); any other warning is a part of the spec the client
# lost: show the whole log and fail.
if grep '^WARNING' "$tmp/generate.log" | grep -vE '^WARNING parsing GET /v1/(episodes|comparisons)/\{id\}/plot\.svg within' >/dev/null; then
  cat "$tmp/generate.log"
  echo "the python generator warned about more than the two plot responses (above)" >&2
  failed+=("python generator warnings")
fi

stage "python: the walkthrough through the generated client"
PYTHONPATH="$tmp/python" CULDESAC_URL=$url "$tmp/venv/bin/python" clients/python/test_generated.py ||
  failed+=("python walkthrough")

stage "typescript: install the pinned tools (npm ci)"
cd clients/typescript
npm ci --no-audit --no-fund --loglevel=error

stage "typescript: generate the types"
rm -rf src/generated dist
npx --no-install openapi-typescript ../../openapi/openapi.json -o src/generated/schema.d.ts --default-non-nullable false

stage "typescript: type-check (tsc --noEmit --strict)"
npx --no-install tsc --noEmit --strict || failed+=("typescript type-check")

stage "typescript: the round trip"
# tsc emits even when the type-check failed, so the round trip still reports.
npx --no-install tsc --strict >/dev/null || true
CULDESAC_URL=$url node dist/roundtrip.js || failed+=("typescript round trip")
cd ../..

if ((${#failed[@]})); then
  printf "generated clients FAILED after %d s: %s\n" "$SECONDS" "$(IFS=,; echo "${failed[*]}")"
  exit 1
fi
echo "generated clients passed in $SECONDS s"
