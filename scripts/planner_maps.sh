#!/bin/sh
# Issue 14's measurements (docs/MAPS.md, "With a map"): the navigator with
# --planner none and --planner global on the 150 BARN worlds (seeds 1,2,3)
# and the Moving AI maze-32-32-4, room-32-32-4 and room-64-64-8 problems
# (seed 1), and with global on the same maps with 10, 20 and 30 % of their
# obstacles missing from the known map (scripts/missing_obstacles.py, seed 1).
# The shared maps are read where they are, never copied. Run from a scratch
# directory, niced (it keeps both cores busy for about ten minutes):
#
#   nice -n 10 sh /path/to/scripts/planner_maps.sh /path/to/shared/maps
#
# Needs `culdesac` on PATH (or CULDESAC=/path/to/culdesac). Writes
# <set>-<planner>.json / .md here and prints the summary table
# (scripts/planner_maps_table.py) on stdout.
set -eu
MAPS=${1:-../shared/maps}
HERE=$(cd "$(dirname "$0")" && pwd)
THREADS=${THREADS:-2}
CULDESAC=${CULDESAC:-culdesac}
SETS="barn maze-32-32-4 room-32-32-4 room-64-64-8"
FRACTIONS="0.1 0.2 0.3"

python3 -c 'import glob, json, subprocess, sys; print(json.dumps([json.loads(subprocess.check_output([sys.argv[2], "import", f])) for f in sorted(glob.glob(sys.argv[1] + "/barn/maps/barn_*.json"))]))' \
  "$MAPS" "$CULDESAC" > barn.json
M=$MAPS/movingai/converted
for m in maze-32-32-4 room-32-32-4 room-64-64-8; do
  # Problems that do not build for the 0.23 m body are skipped and listed (docs/MAPS.md).
  "$CULDESAC" import "$M/$m.txt" --scen "$M/$m.scen.tsv" > "$m.json" 2> "$m.import.err"
done
for set in $SETS; do
  for f in $FRACTIONS; do
    python3 "$HERE/missing_obstacles.py" --fraction "$f" --seed 1 "$set.json" \
      > "$set-missing$f.json" 2> "$set-missing$f.err"
  done
done

run() { # scenarios planner
  case $1 in barn*) seeds=1,2,3; steps=20000 ;; *) seeds=1; steps=30000 ;; esac
  "$CULDESAC" compare --scenarios "$1.json" --controller genetic_fuzzy --planner "$2" \
    --seeds $seeds --max-steps $steps --threads "$THREADS" --markdown "$1-$2.md" > "$1-$2.json"
}
for set in $SETS; do
  run "$set" none
  run "$set" global
  for f in $FRACTIONS; do run "$set-missing$f" global; done
done
python3 "$HERE/planner_maps_table.py" $SETS --fractions $FRACTIONS
