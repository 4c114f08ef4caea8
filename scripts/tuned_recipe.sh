#!/usr/bin/env bash
# The recipe of the shipped tuned controllers (docs/TUNING.md, "Tuned
# built-in controllers"): rebuild the scenario sets from the built-in worlds
# and the shared maps, tune once per sonar model with fixed seeds, and
# compare the result with the shipped data/tuned/*.json bit for bit.
#
#   scripts/tuned_recipe.sh [DIR]                     sets + tune + check
#   STEPS=sets,validate scripts/tuned_recipe.sh DIR   only some steps
#
# Steps: sets (scripts/tuned_sets.py), tune (the two `culdesac tune` runs,
# about 6 min CPU together on a quiet machine; then THEN_SET's fields are set on the result,
# into DIR/ID.controller.json), check (the tuned `params`, the tune file's
# `tuning` block and the fields set equal the shipped ones; exit 1 if not), select (defaults vs
# tuned on the selection sets), validate (defaults vs tuned on every
# validation set; select and validate write Markdown and JSON into DIR),
# ship (write data/tuned/*.json from DIR's tune, select and validate
# outputs; COMMIT names the commit the recipe ran at).
# CULDESAC (default target/release/culdesac), MAPS (default ../shared/maps)
# and THREADS (default: all cores; no result depends on it) can be set in
# the environment.
set -euo pipefail
cd "$(dirname "$0")/.."
DIR=${1:-/tmp/culdesac-tuned-recipe}
CULDESAC=${CULDESAC:-target/release/culdesac}
MAPS=${MAPS:-../shared/maps}
STEPS=${STEPS:-sets,tune,check}
THREADS=${THREADS:+--threads $THREADS}
mkdir -p "$DIR"

# The recipe: the GA's settings, the same for both sonar models ...
TUNE_ARGS=(--population 32 --generations 30 --episode-seeds 1,2,3 --max-steps 15000)
# ... and per shipped controller: its id, its training set, robot overrides,
# and the options and GA seed the selection sets chose (docs/TUNING.md: the
# cone with the clip and the turn-rate limit as genes on the wide training
# set, GA seed 1; the single ray with the 16 genes of the paper on the
# 30-scenario one, the best of GA seeds 1-6, seed 5).
CONTROLLERS=(
  'genetic_fuzzy_tuned train_wide {"beam_rays":5} --genes extended --seed 1'
  'genetic_fuzzy_tuned_ray1 train {"beam_rays":1} --seed 5'
)
# Fields set on a tuned result after the GA, chosen on the selection sets
# (docs/TUNING.md, "Echo memory"): the single ray keeps the GA's genome and
# turns the echo memory on (4 s, 25 degrees); tuning with it on did worse
# on the selection worlds.
declare -A THEN_SET=(
  [genetic_fuzzy_tuned_ray1]='{"memory":{"half_width":0.4363323129985824,"seconds":4}}'
)
VALIDATION=val_paper,val_traps,val_barn,val_movingai_room-32-32-4,val_movingai_room-64-64-8,val_movingai_maze-32-32-4,val_movingai_random-32-32-10

has() { [[ ",$STEPS," == *",$1,"* ]]; }

if has sets; then
  python3 scripts/tuned_sets.py "$DIR" --culdesac "$CULDESAC" --maps "$MAPS"
fi

if has tune; then
  for c in "${CONTROLLERS[@]}"; do
    read -r id train robot options <<<"$c"
    rm -f "$DIR/$id.tune.state.json"
    # shellcheck disable=SC2086
    "$CULDESAC" tune --scenarios "$DIR/$train.json" --robot-json "$robot" "${TUNE_ARGS[@]}" \
      $options $THREADS --out "$DIR/$id.tune.json" > "$DIR/$id.tune.out"
    echo "tuned $id: $(cat "$DIR/$id.tune.out")" >&2
  done
fi

# The controller each step below uses: the tune file, with THEN_SET applied.
for c in "${CONTROLLERS[@]}"; do
  read -r id _ _ _ <<<"$c"
  [ -f "$DIR/$id.tune.json" ] || continue
  python3 scripts/tuned_ship.py set "$DIR/$id.tune.json" "${THEN_SET[$id]:-}" > "$DIR/$id.controller.json"
done

if has check; then
  status=0
  for c in "${CONTROLLERS[@]}"; do
    read -r id _ _ _ <<<"$c"
    python3 scripts/tuned_ship.py check "$DIR/$id.controller.json" "data/tuned/$id.json" \
      "${THEN_SET[$id]:-}" || status=1
  done
  [ $status -eq 0 ] || exit 1
fi

for step in select validate; do
  has $step || continue
  sets=select_barn,select_traps seeds=1,2,3
  if [ $step = validate ]; then sets=$VALIDATION seeds=1,2,3,4,5; fi
  for c in "${CONTROLLERS[@]}"; do
    read -r id _ robot _ <<<"$c"
    rays=$(python3 -c 'import json, sys; print(json.loads(sys.argv[1])["beam_rays"])' "$robot")
    # shellcheck disable=SC2086
    python3 scripts/tuned_eval.py "$DIR" "$sets" --rays "$rays" --controller genetic_fuzzy \
      --controller-file "$DIR/$id.controller.json" --seeds "$seeds" --max-steps 20000 \
      --culdesac "$CULDESAC" $THREADS --markdown "$DIR/$id.$step.md" --json "$DIR/$id.$step.json"
  done
done

if has ship; then
  : "${COMMIT:?set COMMIT to the commit the recipe ran at}"
  for c in "${CONTROLLERS[@]}"; do
    read -r id train robot options <<<"$c"
    python3 scripts/tuned_ship.py ship "$DIR" "$id" "$train" "$robot" "${TUNE_ARGS[*]} $options" "$COMMIT" \
      "${THEN_SET[$id]:-}"
  done
fi
