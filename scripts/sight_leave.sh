#!/bin/sh
# Issue 14, item 5 (docs/MAPS.md, "Leaving the wall on sight"): the
# map-less navigator with the paper's leave rule against
# `switching.sight_range` of 1, 2, 3 and 5 m, and 3 and 5 m with the
# 0.23 m `sight_corridor`, on the nine paper worlds
# (seeds 1-5), the 150 BARN worlds (seeds 1-3), the Moving AI
# maze-32-32-4, room-32-32-4 and room-64-64-8 problems (seed 1) and the four
# lse_arena problems of docs/MAPS.md (seeds 1-3). The shared maps are read
# where they are, never copied. Run from a scratch directory, niced (a few
# minutes of both cores):
#
#   nice -n 10 sh /path/to/scripts/sight_leave.sh /path/to/shared/maps
#
# Needs `culdesac` on PATH (or CULDESAC=/path/to/culdesac). Writes
# <set>.json / <set>.md here (one row per controller in each table).
set -eu
MAPS=${1:-../shared/maps}
CULDESAC=${CULDESAC:-culdesac}

python3 -c 'import glob, json, subprocess, sys; print(json.dumps([json.loads(subprocess.check_output([sys.argv[2], "import", f])) for f in sorted(glob.glob(sys.argv[1] + "/barn/maps/barn_*.json"))]))' \
  "$MAPS" "$CULDESAC" > barn-scenarios.json
M=$MAPS/movingai/converted
for m in maze-32-32-4 room-32-32-4 room-64-64-8; do
  "$CULDESAC" import "$M/$m.txt" --scen "$M/$m.scen.tsv" > "$m-scenarios.json" 2> "$m.import.err"
done
Y=$MAPS/rosmaps/lse_arena/lse_arena.yaml
n=0
for p in "0.5,0.5 3.5,2.5" "1.2,2.3 2.8,2.3" "3.5,0.5 0.6,2.6" "2.8,2.6 1.2,2.6"; do
  set -- $p; n=$((n + 1)); "$CULDESAC" import "$Y" --start "$1" --goal "$2" > "lse-problem-$n.json"
done
python3 -c 'import glob, json; print(json.dumps([json.load(open(f)) for f in sorted(glob.glob("lse-problem-*.json"))]))' > lse-scenarios.json

# The controllers: the paper's rule, then sight ranges (file names label the rows).
echo '{"kind": "genetic_fuzzy", "params": {}}' > paper.json
files="--controller-file paper.json"
for r in 1 2 3 5; do
  echo "{\"kind\": \"genetic_fuzzy\", \"params\": {\"switching\": {\"sight_range\": $r}}}" > "sight-${r}m.json"
  files="$files --controller-file sight-${r}m.json"
done
# ...and with the body-wide corridor test (`sight_corridor`, the body's 0.23 m).
for r in 3 5; do
  echo "{\"kind\": \"genetic_fuzzy\", \"params\": {\"switching\": {\"sight_range\": $r, \"sight_corridor\": 0.23}}}" > "sight-${r}m-corridor.json"
  files="$files --controller-file sight-${r}m-corridor.json"
done

# shellcheck disable=SC2086
"$CULDESAC" compare --builtin u,corner,loop,recursive-u,snail,dead-end,convex-concave,long-wall,open \
  $files --seeds 1,2,3,4,5 --markdown paper-worlds.md > paper-worlds.json
# shellcheck disable=SC2086
"$CULDESAC" compare --scenarios barn-scenarios.json $files --seeds 1,2,3 --max-steps 20000 \
  --markdown barn.md > barn.json
for m in maze-32-32-4 room-32-32-4 room-64-64-8; do
  # shellcheck disable=SC2086
  "$CULDESAC" compare --scenarios "$m-scenarios.json" $files --seeds 1 --max-steps 30000 \
    --markdown "$m.md" > "$m.json"
done
# shellcheck disable=SC2086
"$CULDESAC" compare --scenarios lse-scenarios.json $files --seeds 1,2,3 --markdown lse.md > lse.json
