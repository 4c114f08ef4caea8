#!/usr/bin/env python3
"""Write or check a shipped tuned controller (data/tuned/ID.json).

    python3 scripts/tuned_ship.py check CONTROLLER SHIPPED [SET_JSON]
    python3 scripts/tuned_ship.py ship DIR ID TRAIN ROBOT_JSON TUNE_ARGS COMMIT [SET_JSON]
    python3 scripts/tuned_ship.py set TUNE_OUT SET_JSON

`check`: the `params` and the `tuning` block of a controller file
(`set`, below) and the fields SET_JSON set equal the shipped file's
`params`, `provenance.tuning` and `provenance.set`, exactly
(floats compared as parsed, i.e. bit for bit). A field the tune output has
and the shipped file lacks is reported but allowed: a parameter added to the
navigator after the recipe ran, at its default. Exit 1 on any difference.

`ship`: writes data/tuned/ID.json from DIR/ID.controller.json (tuned on
DIR/TRAIN.json, a set of scripts/tuned_sets.py) and the
DIR/ID.select.json and DIR/ID.validate.json tables of
scripts/tuned_eval.py, with the provenance `GET /v1/controllers` shows.
`set`: prints DIR/ID.controller.json, what the recipe evaluates and
ships: the tune file with the fields of SET_JSON (an object, or empty for
none) set on its `params` after the GA; `ship` records them as
`provenance.set`.

Used by scripts/tuned_recipe.sh.
"""

import json
import sys


def flat(d, at=""):
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(flat(v, f"{at}/{k}"))
        else:
            out[f"{at}/{k}"] = v
    return out


def check(tune_out: str, shipped_path: str, fields: str = "") -> int:
    tuned = json.load(open(tune_out))
    set_fields_given = json.loads(fields) if fields else None
    shipped = json.load(open(shipped_path))
    a, b = flat(tuned["params"]), flat(shipped["params"])
    diffs = [(k, a.get(k), b.get(k)) for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]
    newer = [k for k, _, s in diffs if s is None and k in a]
    diffs = [d for d in diffs if d[0] not in newer]
    if tuned["tuning"] != shipped["provenance"]["tuning"]:
        diffs.append(("provenance.tuning", tuned["tuning"], shipped["provenance"]["tuning"]))
    if set_fields_given != shipped["provenance"].get("set"):
        diffs.append(("provenance.set", set_fields_given, shipped["provenance"].get("set")))
    if diffs:
        print(f"{shipped_path}: DIFFERS from the recipe's result:", file=sys.stderr)
        for k, x, y in diffs:
            print(f"  {k}: recipe {x!r}, shipped {y!r}", file=sys.stderr)
        return 1
    extra = f" (newer fields, at their defaults: {', '.join(newer)})" if newer else ""
    print(f"{shipped_path}: the recipe's result, bit for bit{extra}", file=sys.stderr)
    return 0


def ship(d: str, id: str, train: str, robot: str, args: str, commit: str, fields: str = "") -> int:
    tune = json.load(open(f"{d}/{id}.controller.json"))
    provenance = {
        "recipe": "scripts/tuned_recipe.sh",
        "command": f"culdesac tune --scenarios {train}.json --robot-json '{robot}' {args}".strip(),
        "commit": commit,
        "robot": json.loads(robot),
        "sets": "built by scripts/tuned_sets.py from the built-in worlds and the shared maps: "
        f"{train}.json to tune on; select_barn.json and select_traps.json to choose the options; "
        "val_*.json to report (docs/TUNING.md, \"Tuned built-in controllers\")",
        "training_set": train,
        "tuning": tune["tuning"],
        "selection": json.load(open(f"{d}/{id}.select.json")),
        "validation": json.load(open(f"{d}/{id}.validate.json")),
    }
    if fields:
        provenance["set"] = json.loads(fields)
    out = {"id": id, "kind": tune["kind"], "params": tune["params"], "provenance": provenance}
    with open(f"data/tuned/{id}.json", "w") as f:
        json.dump(out, f, indent=2)
        f.write("\n")
    print(f"wrote data/tuned/{id}.json", file=sys.stderr)
    return 0


def merge(a: dict, b: dict) -> dict:
    """`a` with `b` over it, nested objects field by field."""
    out = dict(a)
    for k, v in b.items():
        under = a.get(k) if isinstance(a.get(k), dict) else {}
        out[k] = merge(under, v) if isinstance(v, dict) else v
    return out


def set_fields(tune_out: str, fields: str) -> int:
    """Prints the controller the recipe evaluates and ships: the tune file,
    with the JSON object `fields` (may be empty) set on its params."""
    tune = json.load(open(tune_out))
    if fields:
        tune["params"] = merge(tune["params"], json.loads(fields))
    print(json.dumps(tune, indent=2))
    return 0


if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] == "set":
        sys.exit(set_fields(sys.argv[2], sys.argv[3]))
    if len(sys.argv) in (4, 5) and sys.argv[1] == "check":
        sys.exit(check(*sys.argv[2:]))
    if len(sys.argv) in (8, 9) and sys.argv[1] == "ship":
        sys.exit(ship(*sys.argv[2:]))
    sys.exit(__doc__)
