#!/usr/bin/env python3
"""Runs the README's shell blocks as written, in order, against a real server.

    python3 scripts/readme_test.py [target/release/culdesac]

The README promises that every block of its walkthrough runs as pasted. This
checks it: it extracts every ```sh block from README.md, starts
`culdesac serve` on a free port with `./culdesac.db` in a scratch directory
(the quickstart's database, which the keys block names), runs the blocks in
one bash shell (`set -euo pipefail`: a failing command fails the run) with
that directory as the working directory, and then checks each block's output
against what the README's comments say it prints (EXPECTED, below).

The shell is a new reader's: the README has only just been cloned and
built, so no `culdesac` is on `PATH` (every directory of PATH that holds one
is left out) and the binary is where the quickstart's `cargo run --release`
put it, `target/release/culdesac`. The scratch directory looks like the
checkout: it links `examples/`, `openapi/` and `target/release/culdesac` (the
binary under test), so relative paths read as they do there. One thing
differs, mechanically: `localhost:8080` becomes the test server's
`127.0.0.1:PORT` (port 8080 may be taken on a CI machine).

A block preceded by `<!-- readme-test: skip: REASON -->` is not run (the
reason is printed); every other block must have an entry in EXPECTED, and
every entry must match a block, so a new or changed block cannot go
unchecked.
"""

import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
UUID = r"[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}"

# (a line that identifies the block, patterns its stdout must match,
#  patterns its stderr must match, files it must have written)
EXPECTED = [
    ("field() {", [], [], []),
    (
        '"name": "mine"',
        [r'\{"observation":\{"step":1,"t":0\.1,"pose":\{', r'"outcome":null\}\}',
         rf'"status":"ended","episode_id":"{UUID}"'],
        [],
        [],
    ),
    (
        '"scenario_id": "snail", "seed": 1',
        [rf'"id":"{UUID}"', r'"status":"(queued|running|completed)"'],
        [r"HTTP/1\.1 202 Accepted", rf"(?i)location: /v1/episodes/{UUID}"],
        [],
    ),
    (
        "accept: text/event-stream",
        [
            r"event: sample\nid: 0\n",
            r'event: end\ndata: \{[^\n]*"outcome":"reached_goal"',
            rf'\{{"episode_id":"{UUID}","status":"completed","samples":\[\{{"t":0',
            # ?every=500: sample 500 is the NDJSON's second line (its first
            # follows the JSON body, which ends without a newline) and an event
            r'^\{"t":50\.0,"x":',
            r'event: sample\nid: 500\n',
        ],
        [],
        ["snail.svg"],
    ),
    ('{"type": "segment", "from": [-1, 1]', [r'"status":"queued"'], [], []),
    (
        '"planner": {"kind": "global", "lookahead": 0.6}',
        [
            r'"status":"completed"[^\n]*"replans":[1-9]',
            r'"waypoint":\[',
            r'"planner":"(following|aligning)"',
        ],
        [],
        ["planned.svg"],
    ),
    (
        "/v1/tuning-jobs -H",
        [
            r'event: generation\nid: 1\ndata: \{[^\n]*"completed":1',
            r"event: completed\n",
            r'"status":"completed"',
            # the same id in the completed event, the job and the new episode
            rf'"controller_id":"({UUID})"[\s\S]*"controller_id":"\1"[\s\S]*"controller_id":"\1"',
        ],
        [],
        [],
    ),
    (
        "/v1/comparisons -H",
        [r'"status":"completed"', r'"results":\[\{'],
        [],
        ["comparison.svg"],
    ),
    ("/v1/scenarios/import", [r'"format":"text"', rf'"scenarios":\[\{{"id":"{UUID}"'], [], []),
    ("speed_hihg", [r'"status":422', r'"pointer":"/controller/params/fuzzy/speed_hihg"'], [], []),
    ("fields=t,x,y,theta&every=10", [r'"samples":\[\{"t":0(\.0)?,"x":'], [], []),
    (
        "keys create",
        [
            r'^\{"items":\[\],"next_cursor":null\}',
            r'"status":401',
            r"id\tname\tscope\tprefix\tcreated_at\trevoked_at\tstatus\n[^\n]+\talice\twrite\tcds_[^\n]+\t-\tactive\n",
            # The new key sees alice's (no) episodes after the old one is revoked.
            r'\n\{"items":\[\],"next_cursor":null\}\n?not revoked\n',
            r'"status":401[^\n]*"detail":"every API key of this service is revoked',
        ],
        [
            r"revoked key [^ ]+ \(alice\)",
            r"is the last active key[^\n]*401[^\n]*pass --yes",
        ],
        [],
    ),
]


def blocks(readme):
    """(skip reason or None, block text) for every ```sh block."""
    out = []
    lines = readme.splitlines()
    i = 0
    while i < len(lines):
        if lines[i].strip() == "```sh":
            previous = next((p for p in reversed(lines[:i]) if p.strip()), "")
            m = re.match(r"<!-- readme-test: skip: (.+) -->", previous.strip())
            j = i + 1
            while lines[j].strip() != "```":
                j += 1
            out.append((m.group(1) if m else None, "\n".join(lines[i + 1 : j])))
            i = j
        i += 1
    return out


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main():
    binary = os.path.abspath(sys.argv[1] if len(sys.argv) > 1 else "target/release/culdesac")
    with open(os.path.join(ROOT, "README.md"), encoding="utf-8") as f:
        found = blocks(f.read())
    run = [b for reason, b in found if reason is None]
    for reason, b in found:
        if reason is not None:
            print(f"readme_test: not run: {b.splitlines()[0][:60]!r}: {reason}")
    checks = []
    for b in run:
        matching = [e for e in EXPECTED if e[0] in b]
        if len(matching) != 1:
            sys.exit(f"readme_test: {len(matching)} EXPECTED entries match this README block:\n{b}")
        checks.append(matching[0])
    unused = [e[0] for e in EXPECTED if e not in checks]
    if unused:
        sys.exit(f"readme_test: EXPECTED entries that match no README block: {unused}")

    port = free_port()
    scratch = tempfile.mkdtemp(prefix="readme-test-")
    for linked in ("examples", "openapi"):
        os.symlink(os.path.join(ROOT, linked), os.path.join(scratch, linked))
    os.makedirs(os.path.join(scratch, "target", "release"))
    os.symlink(binary, os.path.join(scratch, "target", "release", "culdesac"))
    log = open(os.path.join(scratch, "server.log"), "w")
    server = subprocess.Popen(
        [binary, "serve", "--listen", f"127.0.0.1:{port}", "--database", "./culdesac.db"],
        cwd=scratch,
        stdout=log,
        stderr=log,
    )
    try:
        for _ in range(150):
            try:
                urllib.request.urlopen(f"http://127.0.0.1:{port}/readyz", timeout=1)
                break
            except OSError:
                time.sleep(0.2)
        else:
            sys.exit("readme_test: the server did not become ready")
        script = ["set -euo pipefail"]
        for n, b in enumerate(run):
            b = b.replace("localhost:8080", f"127.0.0.1:{port}")
            script += [f"echo '@@block {n}@@'", f"echo '@@block {n}@@' >&2", b]
        # A new reader's PATH: nothing named culdesac on it.
        path = [d for d in os.environ["PATH"].split(os.pathsep)
                if d and not os.access(os.path.join(d, "culdesac"), os.X_OK)]
        env = dict(os.environ, PATH=os.pathsep.join(path))
        started = time.monotonic()
        done = subprocess.run(
            ["bash", "-c", "\n".join(script)],
            cwd=scratch,
            env=env,
            capture_output=True,
            text=True,
            timeout=900,
        )
        took = time.monotonic() - started
        outs = re.split(r"@@block \d+@@\n", done.stdout)[1:]
        errs = re.split(r"@@block \d+@@\n", done.stderr)[1:]
        if done.returncode != 0:
            print(done.stdout[-4000:], done.stderr[-4000:], sep="\n--- stderr ---\n")
            sys.exit(f"readme_test: the README's blocks exit with {done.returncode} in block {len(outs) - 1}")
        failures = []
        for n, (out, err) in enumerate(zip(outs, errs)):
            with open(os.path.join(scratch, f"block-{n}.out"), "w", encoding="utf-8") as f:
                f.write(out)
            with open(os.path.join(scratch, f"block-{n}.err"), "w", encoding="utf-8") as f:
                f.write(err)
        for n, (check, out, err) in enumerate(zip(checks, outs, errs)):
            key, out_patterns, err_patterns, files = check
            for p in out_patterns:
                if not re.search(p, out, re.MULTILINE):
                    failures.append(f"block {n} ({key!r}): stdout lacks /{p}/:\n{out[:1500]}")
            for p in err_patterns:
                if not re.search(p, err, re.MULTILINE):
                    failures.append(f"block {n} ({key!r}): stderr lacks /{p}/:\n{err[:1500]}")
            for name in files:
                path = os.path.join(scratch, name)
                with open(path, encoding="utf-8") as f:
                    if not f.read(200).lstrip().startswith("<svg"):
                        failures.append(f"block {n} ({key!r}): {name} is not an SVG")
            if not out_patterns and out.strip():
                failures.append(f"block {n} ({key!r}) should print nothing, printed:\n{out[:500]}")
        if failures:
            kept = tempfile.mkdtemp(prefix="readme-test-failed-")
            shutil.copytree(scratch, kept, dirs_exist_ok=True, symlinks=True)
            print("\n".join(failures))
            sys.exit(f"readme_test: {len(failures)} promise(s) not kept; each block's output is in {kept}")
        print(f"readme_test: {len(run)} README blocks ran as written and printed what they promise ({took:.0f} s)")
    finally:
        server.terminate()
        server.wait(timeout=30)
        log.close()
        shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":
    main()
