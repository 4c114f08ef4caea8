#!/usr/bin/env python3
"""Maps that are wrong: give each scenario a `known_world` with some of its
obstacles missing (issue 14).

Reads scenarios as `culdesac import` prints them (one object or an array;
each `world` a grid), writes the same scenarios with `known_world` = the
world less a fraction of its obstacles. `world` stays the truth.

An *obstacle* is a connected piece (4-neighbour) of occupied cells within
one tile of about `--tile` metres: a BARN post cluster is one or a few
pieces; a Moving AI room wall, which is one component across the whole map,
is cut by the tiles into metre-long stretches, so a missing piece is a gap
in the known wall (a door the map shows and the world does not have).
`round(fraction x pieces)` pieces are removed, chosen with a seeded
`random.Random(seed, scenario index)`, so the output depends only on the
arguments. `?` cells are kept.

    python3 scripts/missing_obstacles.py --fraction 0.2 --seed 1 barn.json > barn-missing.json

Prints per scenario on stderr: pieces, removed, occupied cells removed.
"""

import argparse
import json
import random
import sys


def pieces(rows, tile):
    """Connected pieces of '#' cells, each cut to its tile: lists of (r, c)."""
    h, w = len(rows), len(rows[0])
    seen = [[False] * w for _ in range(h)]
    out = []
    for r0 in range(h):
        for c0 in range(w):
            if rows[r0][c0] != "#" or seen[r0][c0]:
                continue
            tr, tc = r0 // tile, c0 // tile
            stack, cells = [(r0, c0)], []
            seen[r0][c0] = True
            while stack:
                r, c = stack.pop()
                cells.append((r, c))
                for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                    rr, cc = r + dr, c + dc
                    if (
                        0 <= rr < h
                        and 0 <= cc < w
                        and not seen[rr][cc]
                        and rows[rr][cc] == "#"
                        and rr // tile == tr
                        and cc // tile == tc
                    ):
                        seen[rr][cc] = True
                        stack.append((rr, cc))
            out.append(cells)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenarios", help="scenario JSON file (object or array), or - for stdin")
    ap.add_argument("--fraction", type=float, default=0.2, help="share of pieces removed (0.2)")
    ap.add_argument("--seed", type=int, default=1, help="seed of the choice (1)")
    ap.add_argument("--tile", type=float, default=1.0, help="tile side, metres (1.0)")
    args = ap.parse_args()
    if not 0.0 <= args.fraction <= 1.0:
        sys.exit("--fraction must be within 0..1")
    text = sys.stdin.read() if args.scenarios == "-" else open(args.scenarios).read()
    data = json.loads(text)
    single = isinstance(data, dict)
    scenarios = [data] if single else data
    cache = {}
    for i, s in enumerate(scenarios):
        grid = s["world"].get("grid")
        if grid is None:
            sys.exit(f"scenario {i} has no grid world")
        key = (json.dumps(grid["rows"]), grid["cell"])
        tile = max(1, round(args.tile / grid["cell"]))
        if key not in cache:
            cache[key] = pieces(grid["rows"], tile)
        found = cache[key]
        rng = random.Random(f"{args.seed}/{i}")
        k = round(args.fraction * len(found))
        removed = rng.sample(range(len(found)), k) if k else []
        rows = [list(r) for r in grid["rows"]]
        cells = 0
        for p in removed:
            for r, c in found[p]:
                rows[r][c] = "."
                cells += 1
        occupied = sum(len(p) for p in found)
        known = {"obstacles": s["world"].get("obstacles", []),
                 "grid": dict(grid, rows=["".join(r) for r in rows])}
        s["known_world"] = known
        print(
            f"{s.get('name', i)}: {len(found)} pieces, removed {k}, "
            f"{cells} of {occupied} occupied cells ({100.0 * cells / max(occupied, 1):.0f}%)",
            file=sys.stderr,
        )
    json.dump(scenarios[0] if single else scenarios, sys.stdout)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
