#!/usr/bin/env python3
"""The architecture invariants a reading of the source can check (ARCHITECTURE.md).

    python3 scripts/check_architecture.py      (from the checkout; CI runs it first)

1. The core is pure: no file of the core modules does I/O, awaits, reads a
   clock or the environment, touches a global random number generator or
   prints. Every listed core path must exist (a renamed folder fails the
   check instead of switching it off), and every module under src/ must be
   either core or a known adapter, so a new module is classified on purpose.
2. Only src/store/ writes SQL (names `sqlx::`).
3. Nothing imports upward: no core module names an adapter (`crate::store`,
   `crate::jobs`, `crate::api`, …), and nothing below the HTTP layer names
   `crate::api` (configuration must not know the routes).

Each finding prints as `path:line: what`, and the script exits 1.
"""

import os
import re
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

CORE = [
    "src/geometry.rs", "src/world", "src/robot.rs", "src/scenario.rs", "src/fuzzy.rs", "src/nav",
    "src/sim", "src/builtin.rs", "src/render.rs", "src/ga", "src/tuning",
    "src/compare.rs", "src/shortest.rs", "src/validation.rs", "src/validation", "src/import",
    "src/fll.rs", "src/plan", "src/astar.rs",
]
# The adapters, and what they may name: everything (the HTTP layer and the
# binary's wiring) or everything but the HTTP layer.
TOP = ["src/api", "src/app.rs", "src/cli", "src/lib.rs", "src/main.rs"]
BELOW_API = ["src/store", "src/jobs", "src/config.rs", "src/sessions.rs", "src/retention.rs",
             "src/metrics.rs", "src/keys.rs"]
ADAPTERS = ["store", "jobs", "api", "app", "cli", "config", "sessions", "retention", "metrics", "keys"]

IMPURE = [
    (r"\btokio\b", "async runtime"),
    (r"\bsqlx\b", "SQL"),
    (r"\baxum\b", "HTTP"),
    (r"\bstd::fs\b", "file I/O"),
    (r"\bstd::net\b", "network I/O"),
    (r"\bstd::env\b", "the environment"),
    (r"\bstd::io::(stdin|stdout|stderr)\b", "standard streams"),
    (r"use std::\{[^}]*\b(fs|net|env)\b", "file, network or environment I/O"),
    (r"\bSystemTime\b", "the wall clock"),
    (r"\bInstant::now\b", "a clock"),
    (r"\bOffsetDateTime::now", "the wall clock"),
    (r"\bthread_rng\b|\brand::random\b|\brand::rng\(|\bgetrandom\b|\bOsRng\b", "a global random number generator"),
    (r"\b(println|print|eprintln|eprint|dbg)!", "printing"),
]


def rust_files(path):
    full = os.path.join(ROOT, path)
    if os.path.isfile(full):
        yield path
        return
    for dirpath, _, names in os.walk(full):
        for name in sorted(names):
            if name.endswith(".rs"):
                yield os.path.relpath(os.path.join(dirpath, name), ROOT)


def code_lines(path):
    """(number, line) of a file's lines with `//` comments removed (doc comments too)."""
    with open(os.path.join(ROOT, path), encoding="utf-8") as f:
        for number, line in enumerate(f, 1):
            yield number, re.sub(r"//.*", "", line)


def main():
    problems = []
    for path in CORE + TOP + BELOW_API:
        if not os.path.exists(os.path.join(ROOT, path)):
            problems.append(f"{path}: listed in scripts/check_architecture.py but missing")
    known = set(CORE + TOP + BELOW_API)
    for entry in sorted(os.listdir(os.path.join(ROOT, "src"))):
        path = f"src/{entry}"
        if path not in known and (entry.endswith(".rs") or os.path.isdir(os.path.join(ROOT, path))):
            problems.append(f"{path}: neither core nor a known adapter in scripts/check_architecture.py")

    upward = re.compile(r"\bcrate::(" + "|".join(ADAPTERS) + r")\b")
    for root in CORE:
        for path in rust_files(root):
            for number, line in code_lines(path):
                for pattern, what in IMPURE:
                    if re.search(pattern, line):
                        problems.append(f"{path}:{number}: the core touches {what}: {line.strip()}")
                if m := upward.search(line):
                    problems.append(f"{path}:{number}: the core names the adapter crate::{m.group(1)}")
    for root in CORE + TOP + BELOW_API:
        for path in rust_files(root):
            if path.startswith("src/store/"):
                continue
            for number, line in code_lines(path):
                if "sqlx::" in line:
                    problems.append(f"{path}:{number}: SQL outside src/store/: {line.strip()}")
    for root in BELOW_API:
        for path in rust_files(root):
            for number, line in code_lines(path):
                if re.search(r"\bcrate::(api|app|cli)\b", line):
                    problems.append(f"{path}:{number}: imports upward, into the HTTP layer: {line.strip()}")

    for p in problems:
        print(p)
    if problems:
        sys.exit(f"check_architecture: {len(problems)} problem(s)")
    files = sum(1 for root in CORE for _ in rust_files(root))
    print(f"check_architecture: the core ({files} files) is pure, only src/store/ writes SQL, "
          "nothing imports upward")


if __name__ == "__main__":
    main()
