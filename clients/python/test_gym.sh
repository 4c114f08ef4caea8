#!/usr/bin/env bash
# Installs clients/python (the culdesac-gym package, pinned dependencies)
# into a throwaway venv with pip and runs test_gym.py against a running
# server:
#
#   clients/python/test_gym.sh http://127.0.0.1:8080
set -euo pipefail
cd "$(dirname "$0")"
url=${1:-${CULDESAC_URL:?usage: clients/python/test_gym.sh URL}}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
python3 -m venv "$tmp/venv"
"$tmp/venv/bin/python" -m pip install --quiet --disable-pip-version-check .
# Run from elsewhere, so the installed package is what is imported.
cp test_gym.py "$tmp/" && cp -r examples "$tmp/examples"
(cd "$tmp" && CULDESAC_URL=$url "$tmp/venv/bin/python" test_gym.py)
