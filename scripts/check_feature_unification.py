#!/usr/bin/env python3
"""Fails when `cargo test` would compile a dependency again after `cargo build`.

Cargo resolves features once per build: the test build includes the
dev-dependencies, and when they turn on more features of a crate the service
also uses (hyper's client for reqwest, say), that crate and every crate above
it are compiled twice — minutes on two cores. This compares the feature sets
of every package in the normal graph with the same packages in the graph that
includes dev-dependencies, and names each difference, so that the fix (adding
the feature in Cargo.toml's [dependencies], see the comment there) is obvious.

Usage: python3 scripts/check_feature_unification.py   (from the checkout)
"""

import subprocess
import sys


def units(edges):
    """The (package, features) pairs of `cargo tree` over `edges`.

    A package built for the host (a proc-macro's or build script's
    dependency) and for the target can carry different features; each pair
    is one compilation, so pairs are compared, not merged per package.
    """
    out = subprocess.run(
        ["cargo", "tree", "--locked", "-e", edges, "-f", "{p}|{f}", "--prefix", "none"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    found = set()
    for line in out.splitlines():
        # `(*)` marks a package already printed; `(proc-macro)` its kind.
        line = line.replace(" (*)", "").replace(" (proc-macro)", "").strip()
        if "|" not in line:
            continue
        package, feats = line.split("|", 1)
        found.add((package.strip(), frozenset(f for f in feats.split(",") if f)))
    return found


def main():
    normal = units("normal,build")
    with_dev = units("normal,build,dev")
    built = {package for package, _ in normal}
    again = sorted((p, f) for p, f in with_dev - normal if p in built)
    if again:
        print("these crates would be compiled again by the test build, with other features:")
        for package, feats in again:
            others = [sorted(g) for p, g in normal if p == package]
            print(f"  {package}\n    test build: {sorted(feats)}\n    build:      {others}")
        print("add the features to [dependencies] in Cargo.toml (see the comment there)")
        return 1
    print(f"feature sets agree: the {len(normal)} compilations of the build graph are reused by the tests")
    return 0


if __name__ == "__main__":
    sys.exit(main())
