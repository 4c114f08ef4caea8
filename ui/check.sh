#!/bin/sh
# Syntax check of every JavaScript module of the viewer, without npm: `node --check` as an
# ES module (plain `node --check file.js` treats a .js file outside a "type": "module"
# package as CommonJS and, on Node 20, passes a module with a syntax error). Skips with a
# note when node is not installed. Run from anywhere: sh ui/check.sh
set -eu
dir=$(dirname "$0")/assets
if ! command -v node >/dev/null 2>&1; then
  echo "ui/check.sh: node not found, JavaScript syntax not checked" >&2
  exit 0
fi
status=0
for f in "$dir"/*.js; do
  if ! node --input-type=module --check < "$f"; then
    echo "ui/check.sh: syntax error in $f" >&2
    status=1
  fi
done
[ "$status" -eq 0 ] && echo "ui/check.sh: $(ls "$dir"/*.js | wc -l) modules parse"
exit "$status"
