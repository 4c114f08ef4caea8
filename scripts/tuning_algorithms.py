#!/usr/bin/env python3
"""GA against CMA-ES at the same evaluation budget (docs/TUNING.md).

    python3 scripts/tuning_algorithms.py run OUT [--bin target/release/culdesac] [--seeds 1,2,3,4,5]
    python3 scripts/tuning_algorithms.py report OUT [--svg docs/img/tuning-algorithms.svg]

`run` tunes with each algorithm and seed on the training set of
docs/TUNING.md (single-ray sonar), validates every tuned controller on the
validation set (`culdesac compare`, five noise seeds), and records each
command's wall and CPU time (user + system of the child) in OUT/times.json.
The GA runs 20 generations of 24 (24 + 19 * 22 = 442 evaluations), CMA-ES
37 generations of lambda = 12 plus its initial mean (1 + 37 * 12 = 445).

`report` reads only what `run` wrote (the state files' per-generation
history, the validation tables, times.json) and prints a Markdown table and
writes an SVG: best fitness so far against evaluations, median over seeds
with the min-max band, one colour per algorithm. The SVG follows
src/render.rs: white background, sans-serif text in #222222, 6-digit hex
colours with fill-opacity for translucency (cairo draws #rrggbbaa opaque),
text widths measured as 0.6 em per character.
"""

import argparse
import json
import math
import os
import re
import resource
import subprocess
import sys
import time

TRAIN = "u,corner,snail,trap-0,trap-1,trap-2,trap-3,trap-4,trap-5"
VAL = ",".join(
    ["loop", "recursive-u", "dead-end", "convex-concave", "long-wall"]
    + [f"trap-{i}" for i in range(100, 120)]
)
ROBOT = '{"beam_rays":1}'
ALGORITHMS = {
    "ga": ["--algorithm", "ga", "--population", "24", "--generations", "20"],
    "cmaes": ["--algorithm", "cmaes", "--generations", "37"],
}
COLOURS = {"ga": "#1f6fd1", "cmaes": "#e8710a"}
LABELS = {"ga": "GA (population 24)", "cmaes": "CMA-ES (λ = 12)"}
TEXT = "#222222"
CHAR_WIDTH_EM = 0.6


def timed(command):
    """Runs `command`; returns (wall s, CPU s of the child)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.monotonic()
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.monotonic() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def run(args):
    os.makedirs(args.out, exist_ok=True)
    times = {}
    for seed in args.seeds.split(","):
        for algorithm, flags in ALGORITHMS.items():
            name = f"{algorithm}-{seed}"
            out = os.path.join(args.out, f"{name}.json")
            tune = [args.bin, "tune", "--builtin", TRAIN, "--robot-json", ROBOT,
                    *flags, "--seed", seed, "--threads", args.threads, "--out", out]
            compare = [args.bin, "compare", "--builtin", VAL, "--robot-json", ROBOT,
                       "--controller-file", out, "--seeds", "1,2,3,4,5",
                       "--threads", args.threads,
                       "--markdown", os.path.join(args.out, f"{name}.val.md")]
            wall, cpu = timed(tune)
            val_wall, val_cpu = timed(compare)
            times[name] = {"tune_wall_s": wall, "tune_cpu_s": cpu,
                           "validate_wall_s": val_wall, "validate_cpu_s": val_cpu}
            print(f"{name}: tune {wall:.1f} s wall, {cpu:.1f} s CPU", file=sys.stderr)
            with open(os.path.join(args.out, "times.json"), "w") as f:
                json.dump(times, f, indent=1)


def curve(path):
    """(evaluations, best fitness so far) after each generation of a state file."""
    with open(path) as f:
        history = json.load(f)["state"]["history"]
    points, best = [], float("-inf")
    for generation in history:
        best = max(best, generation["best_fitness"])
        points.append((generation["evaluations"], best))
    return points


def at(points, evaluations):
    """The best fitness so far once `evaluations` were spent (step function)."""
    value = None
    for spent, best in points:
        if spent <= evaluations:
            value = best
    return value


def reached(path):
    """(reached the goal, runs, mean score) from the summary table of a
    `culdesac compare --markdown` file (| controller | runs | reached the
    goal | mean score |, its first data row)."""
    with open(path) as f:
        lines = f.read().splitlines()
    for line in lines[2:]:
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 4:
            goals = re.match(r"(\d+)", cells[2])
            return int(goals.group(1)), int(cells[1]), float(cells[3])
    raise ValueError(f"no summary row in {path}")


def median(values):
    ordered = sorted(values)
    middle = len(ordered) // 2
    if len(ordered) % 2:
        return ordered[middle]
    return (ordered[middle - 1] + ordered[middle]) / 2


def runs_of(out):
    found = {}
    for name in sorted(os.listdir(out)):
        match = re.fullmatch(r"(ga|cmaes)-(\d+)\.state\.json", name)
        if match:
            found.setdefault(match.group(1), []).append(int(match.group(2)))
    return found


def report(args):
    with open(os.path.join(args.out, "times.json")) as f:
        times = json.load(f)
    runs = runs_of(args.out)
    curves = {a: {s: curve(os.path.join(args.out, f"{a}-{s}.state.json")) for s in seeds}
              for a, seeds in runs.items()}
    budget = min(points[-1][0] for by_seed in curves.values() for points in by_seed.values())
    rows = ["| algorithm | seeds | evaluations | best training fitness at "
            f"{budget} evaluations: median (min–max) | validation: reached the goal, "
            "median (min–max) of 125 | tuning wall time per run, median | tuning CPU time "
            "per run, median |", "|---|---|---|---|---|---|---|"]
    for algorithm in ALGORITHMS:
        if algorithm not in curves:
            continue
        seeds = sorted(curves[algorithm])
        best = [at(curves[algorithm][s], budget) for s in seeds]
        goals = [reached(os.path.join(args.out, f"{algorithm}-{s}.val.md"))[0] for s in seeds]
        walls = [times[f"{algorithm}-{s}"]["tune_wall_s"] for s in seeds]
        cpus = [times[f"{algorithm}-{s}"]["tune_cpu_s"] for s in seeds]
        total = curves[algorithm][seeds[0]][-1][0]
        rows.append(
            f"| {algorithm} | {','.join(map(str, seeds))} | {total} | {median(best):.1f} "
            f"({min(best):.1f}–{max(best):.1f}) | {median(goals):g} ({min(goals)}–{max(goals)}) "
            f"| {median(walls):.1f} s | {median(cpus):.1f} s |")
    per_seed = ["", "| run | best training fitness | validation: reached the goal | "
                "validation: mean score |", "|---|---|---|---|"]
    for algorithm in ALGORITHMS:
        for s in sorted(curves.get(algorithm, {})):
            goals, total, score = reached(os.path.join(args.out, f"{algorithm}-{s}.val.md"))
            per_seed.append(f"| {algorithm} seed {s} | {curves[algorithm][s][-1][1]:.1f} | "
                            f"{goals} / {total} | {score:.1f} |")
    print("\n".join(rows + per_seed))
    if args.svg:
        with open(args.svg, "w") as f:
            f.write(svg(curves, budget))


def svg(curves, budget):
    width, height = 640, 400
    left, right, top, bottom = 64, 24, 36, 100
    plot_w, plot_h = width - left - right, height - top - bottom
    x_max = max(points[-1][0] for by_seed in curves.values() for points in by_seed.values())
    values = [b for by_seed in curves.values() for points in by_seed.values() for _, b in points]
    # Every run is within a few points of the best after some 50
    # evaluations; the axis shows that last stretch, and earlier (lower)
    # values are drawn at its bottom edge, as the caption says.
    y_hi = 2 * math.ceil(max(values) / 2 + 0.5)
    y_lo = y_hi - 16
    step = 2

    def sx(e):
        return left + plot_w * e / x_max

    def sy(v):
        return top + plot_h * (y_hi - max(v, y_lo)) / (y_hi - y_lo)

    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
           f'viewBox="0 0 {width} {height}">',
           f'<rect x="0" y="0" width="{width}" height="{height}" fill="#ffffff"/>',
           f'<rect x="{left}" y="{top}" width="{plot_w}" height="{plot_h}" fill="#ffffff" '
           'stroke="#d0d0d0"/>']

    def text(x, y, s, size=11, anchor="start", extra=""):
        out.append(f'<text x="{x:.1f}" y="{y:.1f}" font-family="sans-serif" font-size="{size}" '
                   f'fill="{TEXT}" text-anchor="{anchor}"{extra}>{s}</text>')

    text(left, 22, "Best training fitness so far against evaluations (single-ray sonar, "
         f"{len(next(iter(curves.values())))} seeds)", size=13)
    value = y_lo
    while value <= y_hi + 1e-9:
        y = sy(value)
        out.append(f'<path d="M{left} {y:.1f}H{left + plot_w}" stroke="#ececec" '
                   'stroke-width="1"/>')
        text(left - 6, y + 4, f"{value:g}", size=10, anchor="end")
        value += step
    tick = 100
    e = 0
    while e <= x_max:
        x = sx(e)
        out.append(f'<path d="M{x:.1f} {top + plot_h}V{top + plot_h + 4}" stroke="{TEXT}"/>')
        text(x, top + plot_h + 16, f"{e}", size=10, anchor="middle")
        e += tick
    text(left + plot_w / 2, top + plot_h + 32,
         f"fitness evaluations (best fitness below {y_lo:g} drawn at {y_lo:g})", anchor="middle")
    text(16, top + plot_h / 2, "best fitness", anchor="middle",
         extra=f' transform="rotate(-90 16 {top + plot_h / 2:.1f})"')
    budget_x = sx(budget)
    out.append(f'<path d="M{budget_x:.1f} {top}V{top + plot_h}" stroke="#888888" '
               'stroke-dasharray="4 3"/>')
    for algorithm in [a for a in ALGORITHMS if a in curves]:
        by_seed = curves[algorithm]
        grid = sorted({e for points in by_seed.values() for e, _ in points})
        band_lo, band_hi, mid = [], [], []
        for e in grid:
            here = [at(points, e) for points in by_seed.values()]
            if any(v is None for v in here):
                continue
            band_lo.append((e, min(here)))
            band_hi.append((e, max(here)))
            mid.append((e, median(here)))

        def steps(points):
            d = []
            for i, (e, v) in enumerate(points):
                if i == 0:
                    d.append(f"M{sx(e):.1f} {sy(v):.1f}")
                else:
                    d.append(f"H{sx(e):.1f}V{sy(v):.1f}")
            return d

        upper = steps(band_hi)
        lower = []
        for i in range(len(band_lo) - 1, -1, -1):
            e, v = band_lo[i]
            lower.append(f"V{sy(v):.1f}")
            if i > 0:
                lower.append(f"H{sx(band_lo[i - 1][0]):.1f}")
        colour = COLOURS[algorithm]
        out.append(f'<path d="{"".join(upper)}{"".join(lower)}Z" fill="{colour}" '
                   'fill-opacity="0.18" stroke="none"/>')
        out.append(f'<path d="{"".join(steps(mid))}" fill="none" stroke="{colour}" '
                   'stroke-width="2"/>')
    # Legend below the plot, measured at 0.6 em per character, wrapped to
    # the picture's width.
    x, y = left, height - 30
    for algorithm in [a for a in ALGORITHMS if a in curves]:
        label = f"{LABELS[algorithm]}: median, band min–max over seeds"
        entry = 24 + len(label) * 11 * CHAR_WIDTH_EM
        if x > left and x + entry > width - right:
            x, y = left, y + 18
        out.append(f'<rect x="{x}" y="{y - 9}" width="18" height="10" fill="{COLOURS[algorithm]}" '
                   'fill-opacity="0.35" stroke="none"/>')
        out.append(f'<path d="M{x} {y - 4}H{x + 18}" stroke="{COLOURS[algorithm]}" '
                   'stroke-width="2"/>')
        text(x + 24, y, label)
        x += entry + 16
    text(budget_x - 4, top + plot_h - 6, f"{budget} evaluations", size=10, anchor="end")
    out.append("</svg>\n")
    return "\n".join(out)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run")
    r.add_argument("out")
    r.add_argument("--bin", default="target/release/culdesac")
    r.add_argument("--seeds", default="1,2,3,4,5")
    r.add_argument("--threads", default="2")
    p = sub.add_parser("report")
    p.add_argument("out")
    p.add_argument("--svg")
    args = parser.parse_args()
    run(args) if args.command == "run" else report(args)


if __name__ == "__main__":
    main()
