#!/usr/bin/env python3
"""Score controllers on the recipe's scenario sets, one table row per set.

    python3 scripts/tuned_eval.py SETS_DIR SET[,SET...] --rays 1|5 \
        [--controller KIND ...] [--controller-file FILE ...] [--seeds 1,2,3] \
        [--max-steps 20000] [--culdesac PATH] [--threads N] [--markdown OUT] [--json OUT]

SETS_DIR is what scripts/tuned_sets.py wrote; SET names a file in it without
`.json` (select, val_barn, val_paper, …). For each set and controller it
runs `culdesac compare` and prints: runs, reached the goal, collisions,
other failures, mean time and path efficiency of the successes, mean score.
The numbers are `compare`'s own rows summed (runs-weighted), nothing else.
"""

import argparse
import json
import os
import subprocess
import sys


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sets_dir")
    ap.add_argument("sets")
    ap.add_argument("--rays", type=int, required=True)
    ap.add_argument("--controller", action="append", default=[])
    ap.add_argument("--controller-file", action="append", default=[])
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--max-steps", default="20000")
    ap.add_argument("--culdesac", default="target/release/culdesac")
    ap.add_argument("--threads", default=None)
    ap.add_argument("--markdown", default=None)
    ap.add_argument("--json", default=None, help="also write the rows as JSON here")
    a = ap.parse_args()
    lines = [
        f"sonar: {'single ray' if a.rays == 1 else f'{a.rays}-ray cone'}; seeds {a.seeds}; {a.max_steps} steps",
        "",
        "| set | controller | runs | reached the goal | collisions | other failures | mean time of a success (s) | path efficiency | mean score |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    table = []
    for name in a.sets.split(","):
        cmd = [a.culdesac, "compare", "--scenarios", os.path.join(a.sets_dir, f"{name}.json"),
               "--robot-json", json.dumps({"beam_rays": a.rays}), "--seeds", a.seeds,
               "--max-steps", a.max_steps]
        for c in a.controller:
            cmd += ["--controller", c]
        for f in a.controller_file:
            cmd += ["--controller-file", f]
        if a.threads:
            cmd += ["--threads", a.threads]
        rows = json.loads(subprocess.check_output(cmd))
        order = []
        for r in rows:
            if r["controller"] not in order:
                order.append(r["controller"])
        for c in order:
            mine = [r for r in rows if r["controller"] == c]
            runs = sum(r["runs"] for r in mine)
            ok = sum(round(r["success_rate"] * r["runs"]) for r in mine)
            coll = sum(r["failures"].get("collision", 0) for r in mine)
            other = sum(v for r in mine for k, v in r["failures"].items() if k != "collision")
            succ = [(round(r["success_rate"] * r["runs"]), r) for r in mine if r["success_rate"] > 0]
            n = sum(k for k, _ in succ)
            t = sum(k * r["mean_time_s"] for k, r in succ) / n if n else float("nan")
            eff = sum(k * r["path_efficiency"] for k, r in succ if r["path_efficiency"] is not None) / n if n else float("nan")
            score = sum(r["runs"] * r["mean_score"] for r in mine) / runs
            table.append({"set": name, "controller": c, "runs": runs, "reached_goal": ok,
                          "collisions": coll, "other_failures": other,
                          "mean_success_time_s": round(t, 1) if n else None,
                          "path_efficiency": round(eff, 3) if n else None,
                          "mean_score": round(score, 1)})
            lines.append(f"| {name} | {c} | {runs} | {ok} ({ok / runs:.2f}) | {coll} | {other} | {t:.0f} | {eff:.2f} | {score:.1f} |")
    text = "\n".join(lines) + "\n"
    sys.stdout.write(text)
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"sonar_rays": a.rays, "seeds": a.seeds, "max_steps": int(a.max_steps), "rows": table}, f, indent=1)
            f.write("\n")
    if a.markdown:
        with open(a.markdown, "w") as f:
            f.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
