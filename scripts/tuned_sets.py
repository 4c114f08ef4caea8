#!/usr/bin/env python3
"""Write the scenario sets of the tuned built-in controllers' recipe.

    python3 scripts/tuned_sets.py OUT_DIR [--culdesac PATH] [--maps DIR]

Everything comes from the built-in worlds (`culdesac scenario NAME`) and the
shared maps (`culdesac import`), never from a file in the repository, so
the sets are rebuilt from their sources every time. Three disjoint sets
(docs/TUNING.md, "Tuned built-in controllers"):

- train.json (30 scenarios): u, corner, snail, trap-0 … trap-5; the BARN
  worlds n ≡ 2 (mod 18) (17 worlds: 2, 20, …, 290); four Moving AI
  room-32-32-4 problems (the 7th, 20th, 33rd and 46th the importer keeps).
- train_wide.json (63 scenarios, the shipped cone's; docs/TUNING.md):
  train.json with the BARN worlds n ≡ 2 (mod 6) (50, the 17 above among
  them) in place of its 17. Over the service's 32 a job; `culdesac tune`
  takes up to 256.
- select_barn.json, select_traps.json (model selection, never trained
  on): the BARN worlds n ≡ 4 (mod 6) (50); trap-200 … trap-219.
- validation: files never used to train or select, one per family:
  val_paper.json (the nine paper worlds: u, corner and snail are also in
  training, the other six are not), val_traps.json (trap-100 … trap-119),
  val_barn.json (the BARN challenge's 50 DWA worlds, n ≡ 0 (mod 6)),
  val_movingai_<map>.json (room-32-32-4 less the four trained problems,
  room-64-64-8, maze-32-32-4, random-32-32-10).

The files are written with sorted keys and no floats touched: `culdesac`'s
own JSON is parsed and re-dumped by Python's json, which round-trips floats.
"""

import argparse
import json
import os
import subprocess
import sys

PAPER = ["open", "corner", "u", "loop", "recursive-u", "snail", "dead-end", "convex-concave", "long-wall"]
TRAIN_TRAPS = ["u", "corner", "snail"] + [f"trap-{n}" for n in range(6)]
TRAIN_BARN = list(range(2, 300, 18))
TRAIN_WIDE_BARN = list(range(2, 300, 6))
SELECT_BARN = list(range(4, 300, 6))
VAL_BARN = list(range(0, 300, 6))
TRAIN_ROOM_INDICES = [6, 19, 32, 45]
VAL_MOVINGAI = ["room-32-32-4", "room-64-64-8", "maze-32-32-4", "random-32-32-10"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--culdesac", default="target/release/culdesac")
    ap.add_argument("--maps", default="../shared/maps")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)

    def run(*args: str):
        return json.loads(subprocess.check_output([a.culdesac, *args], stderr=subprocess.DEVNULL))

    def scenario(name: str):
        return run("scenario", name)

    def barn(n: int):
        return run("import", os.path.join(a.maps, "barn", "maps", f"barn_{n:03d}.json"))

    def movingai(m: str):
        conv = os.path.join(a.maps, "movingai", "converted")
        return run("import", os.path.join(conv, f"{m}.txt"), "--scen", os.path.join(conv, f"{m}.scen.tsv"))

    assert not set(TRAIN_BARN) & set(SELECT_BARN) and not set(TRAIN_BARN) & set(VAL_BARN)
    assert not set(SELECT_BARN) & set(VAL_BARN)
    assert not set(TRAIN_WIDE_BARN) & (set(SELECT_BARN) | set(VAL_BARN))

    room = movingai("room-32-32-4")
    train_rooms = [room[i] for i in TRAIN_ROOM_INDICES]
    sets = {
        "train": [scenario(n) for n in TRAIN_TRAPS] + [barn(n) for n in TRAIN_BARN] + train_rooms,
        "train_wide": [scenario(n) for n in TRAIN_TRAPS] + [barn(n) for n in TRAIN_WIDE_BARN] + train_rooms,
        "select_barn": [barn(n) for n in SELECT_BARN],
        "select_traps": [scenario(f"trap-{n}") for n in range(200, 220)],
        "val_paper": [scenario(n) for n in PAPER],
        "val_traps": [scenario(f"trap-{n}") for n in range(100, 120)],
        "val_barn": [barn(n) for n in VAL_BARN],
    }
    for m in VAL_MOVINGAI:
        problems = room if m == "room-32-32-4" else movingai(m)
        trained = {s["name"] for s in train_rooms}
        sets[f"val_movingai_{m}"] = [s for s in problems if s["name"] not in trained]
    names = {s["name"] for k in ("train", "train_wide") for s in sets[k]}
    for k, v in sets.items():
        if not k.startswith("train"):
            assert k == "val_paper" or not {s["name"] for s in v} & names, k
        with open(os.path.join(a.out, f"{k}.json"), "w") as f:
            json.dump(v, f, sort_keys=True)
            f.write("\n")
        print(f"{k}: {len(v)} scenarios", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
