#!/usr/bin/env python3
"""Renders culdesac's pictures with cairo (CairoSVG) and fails on any problem.

    scripts/render_check.py [BINARY] [--keep DIR]

BINARY defaults to target/release/culdesac. Writes the SVG of one episode in
every paper world (genetic_fuzzy, seed 1), one episode that ends in a
collision (pure_fuzzy in `u`) and one comparison grid (two worlds × two
controllers), then for each picture:

- requires no 8-digit (#rrggbbaa) or 4-digit (#rgba) hex colour: cairo draws
  them opaque;
- renders it to PNG with cairosvg (a render error fails the check);
- requires a picture that is not blank and that shows the wall colour, a
  real-target path (in every picture) and a virtual-target path where the
  SVG draws one;
- requires the collision mark and legend entry in the collision run and the
  grid, and a seed label in every grid panel.

With --keep DIR the SVGs and PNGs stay in DIR (to look at them). Exits 1
naming what is wrong. Needs the pins in scripts/requirements-render.txt.
"""

import io
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import cairosvg
from PIL import Image

WORLDS = ["open", "corner", "u", "loop", "recursive-u", "snail", "dead-end",
          "convex-concave", "long-wall"]
WALL = (0x3C, 0x3C, 0x3C)
REAL = (0x1F, 0x6F, 0xD1)
VIRTUAL = (0xE8, 0x71, 0x0A)
ALPHA_HEX = re.compile(r'#(?:[0-9a-fA-F]{8}|[0-9a-fA-F]{4})"')


def fail(msg):
    print(f"render_check: {msg}", file=sys.stderr)
    sys.exit(1)


def near(pixels, colour, tol=24):
    return any(all(abs(p[i] - colour[i]) <= tol for i in range(3)) for p in pixels)


def check(svg_path, expect_collision=False, panels=None):
    text = svg_path.read_text()
    if ALPHA_HEX.search(text):
        fail(f"{svg_path.name}: a colour with an alpha digit ({ALPHA_HEX.search(text).group(0)})")
    try:
        png = cairosvg.svg2png(bytestring=text.encode(), output_width=900)
    except Exception as e:  # any render error fails the check
        fail(f"{svg_path.name}: cairosvg cannot render it: {e!r}")
    png_path = svg_path.with_suffix(".png")
    png_path.write_bytes(png)
    img = Image.open(io.BytesIO(png)).convert("RGB")
    if img.width != 900:
        fail(f"{svg_path.name}: rendered {img.width} px wide, asked for 900")
    colours = img.getcolors(maxcolors=1 << 20) or []
    pixels = [c for _, c in colours]
    if len(pixels) < 8:
        fail(f"{svg_path.name}: the picture is (nearly) blank: {len(pixels)} colours")
    if not near(pixels, WALL, tol=6):
        fail(f"{svg_path.name}: no wall pixels in the render")
    # Every picture has a path toward the real target (each run starts
    # with one); a virtual-target path only where the switch fired. A path
    # is a <polyline> stroked in its colour: if none is found for the real
    # target, the markup changed and this check must learn it, not skip.
    for name, colour in (("real", REAL), ("virtual", VIRTUAL)):
        hexed = "#%02x%02x%02x" % colour
        drawn = re.search(rf'<polyline [^>]*stroke="{hexed}"', text)
        if name == "real" and not drawn:
            fail(f"{svg_path.name}: no real-target path (<polyline stroke=\"{hexed}\">) in the SVG")
        if drawn and not near(pixels, colour):
            fail(f"{svg_path.name}: the {name}-target path is in the SVG but not in the render")
    if expect_collision:
        if text.count('class="collision"') < 2:
            fail(f"{svg_path.name}: a collision run needs its mark and its legend entry")
        if not near(pixels, (0xD6, 0x27, 0x28)):
            fail(f"{svg_path.name}: the collision mark does not show in the render")
    if panels is not None:
        seeds = len(re.findall(r'class="caption"[^>]*>seed \d+ · ', text))
        if seeds != panels:
            fail(f"{svg_path.name}: {seeds} seed labels for {panels} panels")
    print(f"ok {svg_path.name} ({img.width}×{img.height})")


def main():
    args = sys.argv[1:]
    keep = None
    if "--keep" in args:
        i = args.index("--keep")
        keep = Path(args[i + 1])
        del args[i:i + 2]
    binary = args[0] if args else "target/release/culdesac"
    out = keep or Path(tempfile.mkdtemp(prefix="render-check-"))
    out.mkdir(parents=True, exist_ok=True)

    def culdesac(*a):
        r = subprocess.run([binary, *a], capture_output=True, text=True)
        if r.returncode != 0:
            fail(f"culdesac {' '.join(a)} exited {r.returncode}: {r.stderr.strip()}")

    for world in WORLDS:
        path = out / f"{world}.svg"
        culdesac("run", "--builtin", world, "--seed", "1", "--svg", str(path))
        check(path)
    path = out / "u-pure_fuzzy.svg"
    culdesac("run", "--builtin", "u", "--controller", "pure_fuzzy", "--seed", "1",
             "--svg", str(path))
    check(path, expect_collision=True)
    path = out / "grid.svg"
    culdesac("compare", "--builtin", "u,snail", "--controller", "genetic_fuzzy",
             "--controller", "pure_fuzzy", "--seeds", "2", "--svg", str(path))
    check(path, expect_collision=True, panels=4)


if __name__ == "__main__":
    main()
