#!/usr/bin/env python3
"""Loads culdesac's FLL export in pyfuzzylite and replays trajectories through it.

    scripts/fll_check.py BINARY URL

BINARY is target/release/culdesac (its `flc_replay` example is expected
beside it in target/release/examples/); URL a running server. For the
default navigator (`genetic_fuzzy`) and for a controller tuned on the server
for the occasion, the check

1. fetches `GET /v1/controllers/{id}/export?format=fll` and loads it with
   pyfuzzylite's FllImporter; `culdesac export` of the same controller
   (by kind, or from the controller's JSON) must give the same engine;
2. runs an episode with the controller in a world where it follows walls
   (the snail, so both target modes occur) and fetches its trajectory;
3. sets the inputs `r rf f lf l no target_angle` of every sample, processes
   the engine, and compares `steer`
   - with `Flc::infer` on the same recorded inputs (the `flc_replay`
     example, full precision): within 1e-9 on every sample it marks
     `fll_exact` (outside the target-side hysteresis band, and where rule 9
     does not fire with its tie-break on);
   - with the trajectory's recorded `steer` itself: within 5e-5 on those
     samples, the most that rounding every input and the output to 1e-6 on
     the wire can move Eq. 1 (docs/PAPER.md, "Exporting to FLL").

It fails if fewer than half the samples are comparable, so it cannot pass on
an empty or degenerate run. Needs the pins in scripts/requirements-fll.txt.
"""

import json
import math
import os
import subprocess
import sys
import tempfile
import urllib.request
from pathlib import Path

import fuzzylite as fl
import numpy

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "examples" / "python"))
from culdesac_client import Culdesac  # noqa: E402

INPUTS = ["r", "rf", "f", "lf", "l", "no"]
EXACT = 1e-9
ROUNDING = 5e-5


def fail(msg):
    print(f"fll_check: {msg}", file=sys.stderr)
    sys.exit(1)


def fetch_text(url):
    with urllib.request.urlopen(url, timeout=30) as resp:
        if resp.status != 200:
            fail(f"{url} answered {resp.status}")
        ctype = resp.headers.get("Content-Type", "")
        if not ctype.startswith("text/plain"):
            fail(f"{url}: Content-Type {ctype!r}, expected text/plain")
        disposition = resp.headers.get("Content-Disposition", "")
        if "filename=" not in disposition or ".fll" not in disposition:
            fail(f"{url}: Content-Disposition {disposition!r} names no .fll file")
        return resp.read().decode("utf-8")


def engine_of(text, where):
    try:
        engine = fl.FllImporter().from_string(text)
    except Exception as e:
        fail(f"{where}: pyfuzzylite cannot load it: {e!r}")
    errors = []
    if not engine.is_ready(errors):
        fail(f"{where}: the engine is not ready: {errors}")
    names = [v.name for v in engine.input_variables]
    if names != INPUTS + ["target_angle"]:
        fail(f"{where}: inputs {names}")
    if [v.name for v in engine.output_variables] != ["steer", "speed"]:
        fail(f"{where}: outputs {[v.name for v in engine.output_variables]}")
    rules = sum(len(b.rules) for b in engine.rule_blocks)
    if rules != 18:
        fail(f"{where}: {rules} rules, expected 18")
    return engine


def evaluate(engine, sample):
    for name in INPUTS:
        engine.input_variable(name).value = sample["grades"][name]
    engine.input_variable("target_angle").value = sample["target_angle"]
    engine.process()
    return float(numpy.ravel(engine.output_variable("steer").value)[0])


def same_engine(a, b):
    """Two exports of one controller: the same text once the comment is gone."""
    def body(text):
        return [l for l in text.splitlines() if not l.startswith("#")]
    return body(a) == body(b)


def check(client, url, binary, controller, scratch):
    cid = controller["id"]
    text = fetch_text(f"{url}/v1/controllers/{cid}/export?format=fll")
    engine = engine_of(text, f"export of {cid}")
    # The CLI's export of the same controller.
    if controller["source"] == "builtin":
        cli_args = [cid]
    else:
        path = scratch / f"{cid}.json"
        path.write_text(json.dumps(controller))
        cli_args = [str(path)]
    cli_text = subprocess.run([binary, "export", *cli_args, "--format", "fll"],
                              check=True, capture_output=True, text=True).stdout
    engine_of(cli_text, f"culdesac export {cli_args[0]}")
    if not same_engine(text, cli_text):
        fail(f"{cid}: the API's and the CLI's exports differ outside the comment")

    episode = client.run_episode(scenario_id="snail", controller_id=cid, seed=1, max_steps=6000)
    samples = client.trajectory_ndjson(episode["id"])
    if len(samples) < 100:
        fail(f"{cid}: only {len(samples)} samples in the snail")
    params = scratch / f"{cid}.fuzzy.json"
    params.write_text(json.dumps(controller["params"]["fuzzy"]))
    replay = Path(binary).parent / "examples" / "flc_replay"
    reference = subprocess.run(
        [str(replay), str(params)], check=True, capture_output=True, text=True,
        input="".join(json.dumps(s) + "\n" for s in samples)).stdout.splitlines()
    reference = [json.loads(line) for line in reference]
    if len(reference) != len(samples):
        fail(f"{cid}: flc_replay gave {len(reference)} lines for {len(samples)} samples")

    compared = 0
    worst_exact = worst_recorded = 0.0
    modes = set()
    for sample, ref in zip(samples, reference):
        if not ref["fll_exact"]:
            continue
        steer = evaluate(engine, sample)
        if not math.isfinite(steer):
            fail(f"{cid}: sample {ref['index']}: FLL gives {steer}")
        exact = abs(steer - ref["steer"])
        recorded = abs(steer - sample["steer"])
        if exact > EXACT:
            fail(f"{cid}: sample {ref['index']}: FLL {steer!r}, Flc {ref['steer']!r} "
                 f"(|d| = {exact:.3g} > {EXACT})")
        if recorded > ROUNDING:
            fail(f"{cid}: sample {ref['index']}: FLL {steer!r}, recorded {sample['steer']!r} "
                 f"(|d| = {recorded:.3g} > {ROUNDING})")
        worst_exact = max(worst_exact, exact)
        worst_recorded = max(worst_recorded, recorded)
        modes.add(sample["mode"])
        compared += 1
    if compared * 2 < len(samples):
        fail(f"{cid}: only {compared} of {len(samples)} samples comparable")
    print(f"fll_check: {cid}: {compared} of {len(samples)} samples ({', '.join(sorted(modes))} "
          f"target), FLL vs Flc at most {worst_exact:.2g}, vs recorded steer at most "
          f"{worst_recorded:.2g}")


def main():
    if len(sys.argv) != 3:
        fail("usage: fll_check.py BINARY URL")
    binary, url = sys.argv[1], sys.argv[2].rstrip("/")
    client = Culdesac(url)
    job = client.create_tuning_job(scenario_ids=["u"], population=4, generations=2, seed=5,
                                   max_steps=4000, episode_seeds=[1])
    for _ in client.tuning_events(job["id"]):
        pass
    done = client.tuning_job(job["id"])
    if done["status"] != "completed":
        fail(f"the tuning job ended {done['status']}")
    with tempfile.TemporaryDirectory() as tmp:
        scratch = Path(tmp)
        for cid in ["genetic_fuzzy", done["controller_id"]]:
            check(client, url, binary, client.controller(cid), scratch)
    # An unknown format is a 400 naming the parameter.
    try:
        urllib.request.urlopen(f"{url}/v1/controllers/genetic_fuzzy/export?format=xml", timeout=30)
        fail("format=xml was accepted")
    except urllib.error.HTTPError as e:
        problem = json.loads(e.read())
        if e.code != 400 or problem.get("errors", [{}])[0].get("parameter") != "format":
            fail(f"format=xml: {e.code} {problem}")


if __name__ == "__main__":
    main()
