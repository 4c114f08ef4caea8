#!/usr/bin/env python3
"""The summary table of scripts/planner_maps.sh (docs/MAPS.md, "With a map").

Reads the `culdesac compare` rows it wrote (<set>-none.json, <set>-global.json,
<set>-missing<f>-global.json in the current directory) and prints one
Markdown row per map set and run: runs, success rate, mean time and mean
path efficiency of the successful runs, and the failures by outcome.

    python3 scripts/planner_maps_table.py barn maze-32-32-4 --fractions 0.1 0.2 0.3
"""

import argparse
import json
from collections import Counter


def summary(path):
    rows = json.load(open(path))
    runs = sum(r["runs"] for r in rows)
    ok = sum(r["success_rate"] * r["runs"] for r in rows)
    # Per-scenario means over the successful runs, weighted by them.
    timed = [(r["mean_time_s"], r["success_rate"] * r["runs"]) for r in rows if r["success_rate"] > 0]
    eff = [(r["path_efficiency"], r["success_rate"] * r["runs"]) for r in rows
           if r["success_rate"] > 0 and r.get("path_efficiency") is not None]
    failures = Counter()
    for r in rows:
        failures.update(r["failures"])

    def mean(pairs):
        w = sum(n for _, n in pairs)
        return sum(v * n for v, n in pairs) / w if w else float("nan")

    return runs, round(ok), mean(timed), mean(eff), failures


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("sets", nargs="+")
    ap.add_argument("--fractions", nargs="*", default=[])
    args = ap.parse_args()
    print("| maps | planner | known map | runs | success | time (s) | efficiency | failures |")
    print("|---|---|---|---|---|---|---|---|")
    for s in args.sets:
        cases = [(f"{s}-none.json", "none", "—"), (f"{s}-global.json", "global", "exact")]
        cases += [(f"{s}-missing{f}-global.json", "global", f"{round(100 * float(f))} % of obstacles missing")
                  for f in args.fractions]
        for path, planner, known in cases:
            runs, ok, t, e, failures = summary(path)
            fails = ", ".join(f"{n} {k}" for k, n in sorted(failures.items())) or "–"
            print(f"| {s} | {planner} | {known} | {runs} | **{100 * ok / runs:.1f} %** ({ok}) "
                  f"| {t:.0f} | {e:.2f} | {fails} |")


if __name__ == "__main__":
    main()
