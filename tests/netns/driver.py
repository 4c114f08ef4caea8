#!/usr/bin/env python3
"""The multi-host test's workload and checks (tests/netns/run.sh makes the hosts).

On the namespaces run.sh made, with PostgreSQL on its own host:

1. creates an admin key, starts `culdesac serve --workers 0` on the API host,
   submits one tuning job and 200 episodes (the nine built-in worlds, three
   controllers, mixed seeds) to the API host's address, then starts
   `culdesac worker` on each worker host;
2. once the tuning job is on a worker (its coordinator) with a generation
   stored, and before its last one, waits — reading both workers' logs
   (`chunk claimed`, `chunk completed`) — until the victim (`--victim`: the
   coordinator, or the other worker) has just claimed a work chunk of the
   generation being evaluated while the other worker holds or has done
   chunks of that same generation, SIGKILLs it, and checks in the database
   that the chunk is still `running` under the dead worker's claim (killed
   mid-chunk) and that the job is not finished;
3. waits until everything has finished (the survivor reclaims the dead
   worker's jobs after `--lease-ms`), then checks nothing was lost: all 200
   episodes and the tuning job completed, none failed, the database's job
   counts (`culdesac_jobs`) add up, and every job the dead worker held was
   run again (its `attempts` say so), and the chunk it held was reclaimed
   (`culdesac_work_chunks_total{event="reclaimed"}` on the API process or
   the survivor) and claimed again by the survivor as attempt 2;
4. runs the same requests, in the same order, on ONE `culdesac serve` on a
   SQLite file and checks every result is equal: each episode's outcome,
   metrics and whole trajectory (every field of every sample), and the
   tuning job's result (best genome, fitness, evaluations), its progress,
   every generation event and the tuned controller's parameters.

It prints which worker did what (episodes, tuning chunks, generations).
"""

import argparse
import datetime
import hashlib
import json
import os
import re
import signal
import subprocess
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "scripts"))
from cluster import Api, Proc, metric, tail  # noqa: E402

WORLDS = ["open", "corner", "u", "loop", "recursive-u", "snail", "dead-end", "convex-concave", "long-wall"]
CONTROLLERS = ["genetic_fuzzy", "pure_fuzzy", "bug2"]
EPISODES = 200
LEASE_MS = 2000
# Several generations, each long enough (about a second on 2 shared cores)
# that the SIGKILL lands inside one.
TUNING = {
    "scenario_ids": ["u", "snail"],
    "population": 32,
    "generations": 6,
    "seed": 13,
    "episode_seeds": [1, 2, 3, 4, 5, 6, 7, 8],
    "max_steps": 6000,
}
# Flags of every API-serving process: no quota or rate limit gets in the way
# of 201 jobs from one client (they do not change any result).
ADMISSION = [
    "--quota-active-jobs", "0", "--rate-limit-per-key", "0", "--rate-limit-per-address", "0",
    "--episode-queue", "1000",
]


def episode_requests():
    return [
        {
            "scenario_id": WORLDS[i % len(WORLDS)],
            "controller_id": CONTROLLERS[(i // len(WORLDS)) % len(CONTROLLERS)],
            "seed": (i * 7919) % 1009,
            "max_steps": 2500,
        }
        for i in range(EPISODES)
    ]


def episode_result(api, job):
    """What must be equal across runs: everything but ids, owners and times."""
    _, body = api.request("GET", f"/v1/episodes/{job['id']}/trajectory")
    samples = json.loads(body)["samples"]
    digest = hashlib.sha256(json.dumps(samples, sort_keys=True).encode()).hexdigest()
    keep = ("status", "outcome", "metrics", "samples", "stored_every", "seed", "max_steps",
            "scenario_id", "scenario_name", "controller", "error")
    return {**{k: job.get(k) for k in keep}, "trajectory_sha256": digest, "trajectory_samples": len(samples)}


def tuning_result(api, job):
    events = api.sse(f"/v1/tuning-jobs/{job['id']}/events")
    generations = [json.loads(data) for event, _, data in events if event == "generation"]
    ends = [(event, json.loads(data)) for event, _, data in events if event != "generation"]
    assert len(ends) == 1 and ends[0][0] == "completed", f"tuning stream ended with {ends}"
    controller = api.get(f"/v1/controllers/{job['controller_id']}")
    return {
        "status": job["status"],
        "result": job["result"],
        "progress": job["progress"],
        "config": job["config"],
        "generations": generations,
        "completed_result": ends[0][1]["result"],
        "controller": {"kind": controller["kind"], "params": controller["params"]},
    }


def log(msg):
    print(f"[netns {time.strftime('%H:%M:%S')}] {msg}", flush=True)


def parse_host(spec, parts):
    fields = spec.split("=")
    if len(fields) != parts:
        sys.exit(f"bad host spec {spec!r}")
    return fields


def lines_naming(proc, job_id, what):
    return [line for line in proc.log_text().splitlines() if f"job_id={job_id}" in line and what in line]


def jobs_in(proc, what):
    """Job ids of the log lines that contain `what`."""
    out = set()
    for line in proc.log_text().splitlines():
        if what in line and "job_id=" in line:
            out.add(line.split("job_id=", 1)[1].split()[0])
    return out


FIELD = re.compile(r"(\w+)=(\S+)")


def chunk_lines(proc, job_id, what):
    """`{(round, chunk): [attempt, …]}` of a worker's log lines `what` about job_id's chunks."""
    out = {}
    for line in lines_naming(proc, job_id, what):
        fields = dict(FIELD.findall(line))
        key = (int(fields["round"]), int(fields["chunk"]))
        out.setdefault(key, []).append(int(fields.get("attempt", 0)))
    return out


def chunk_claims(proc, job_id):
    return chunk_lines(proc, job_id, "chunk claimed")


def open_chunks(proc, job_id):
    """The (round, chunk)s a worker claimed and has not yet stored."""
    return set(chunk_claims(proc, job_id)) - set(chunk_lines(proc, job_id, "chunk completed"))


def psql(database, sql):
    return subprocess.run(["psql", "-Atq", database, "-c", sql], check=True, capture_output=True,
                          text=True).stdout.strip()


def multi_host(args):
    api_ns, api_ip = parse_host(args.api, 2)
    workers_spec = [parse_host(w, 3) for w in args.worker]
    created = subprocess.run(
        ["ip", "netns", "exec", api_ns, args.bin, "keys", "create", "--database", args.database,
         "--name", "netns", "--scope", "admin"],
        check=True, capture_output=True, text=True,
    )
    token = created.stdout.strip()
    procs = []
    try:
        api_proc = Proc.start(
            "api", args.bin,
            ["serve", "--listen", f"{api_ip}:8080", "--workers", "0", "--database", args.database,
             "--lease-ms", str(LEASE_MS), *ADMISSION],
            "listening on ", os.path.join(args.work, "api.log"), netns=api_ns,
        )
        procs.append(api_proc)
        api = Api(f"http://{api_proc.addr}", token)
        log(f"API process {api_proc.pid} in {api_ns} at {api_proc.addr}; database {args.database}")

        tuning = api.post("/v1/tuning-jobs", TUNING)
        episode_ids = [api.post("/v1/episodes", body)["id"] for body in episode_requests()]
        assert api.get(f"/v1/tuning-jobs/{tuning['id']}")["status"] == "queued", "no worker exists yet"
        log(f"submitted tuning job {tuning['id']} and {len(episode_ids)} episodes to {api.base}")

        workers = {}
        for name, ns, ip in workers_spec:
            proc = Proc.start(
                name, args.bin,
                ["worker", "--database", args.database, "--health-listen", f"{ip}:9090",
                 "--lease-ms", str(LEASE_MS)],
                "health listening on ", os.path.join(args.work, f"{name}.log"), netns=ns,
            )
            procs.append(proc)
            workers[name] = proc
            health = Api(f"http://{proc.addr}").get("/healthz")
            assert health["workers"] and health["database"], health
            log(f"worker {name} ({proc.pid}) in {ns}, health at {proc.addr}: {health}")

        # Wait until the tuning job is on a worker (its coordinator), past a
        # stored generation and before its last one, and the victim has just
        # claimed a work chunk of the generation being evaluated while the
        # other worker evaluates chunks of that same generation — read from
        # their logs ("chunk claimed" / "chunk completed") — then SIGKILL it.
        deadline = time.monotonic() + 300
        last_chance = TUNING["generations"] - 2
        seen, primed = set(), False
        while True:
            job = api.get(f"/v1/tuning-jobs/{tuning['id']}")
            done = job["progress"]["generation"]
            assert job["status"] in ("queued", "running"), f"tuning job ended before the kill: {job}"
            assert done <= last_chance, (
                "the tuning job got past its second-to-last generation before the test saw a worker "
                f"claim one of its chunks: make its generations longer ({job})")
            assert time.monotonic() < deadline, f"the tuning job never fanned out over both workers: {job}"
            holders = [w for w in workers.values() if lines_naming(w, tuning["id"], "tuning started")]
            if job["status"] == "running" and holders and 1 <= done:
                coordinator = holders[0]
                victim = coordinator if args.victim == "coordinator" else next(
                    w for w in workers.values() if w is not coordinator)
                survivor = next(w for w in workers.values() if w is not victim)
                held = open_chunks(victim, tuning["id"])
                # Fresh: first seen in this poll, so most of its evaluation is
                # still ahead (a chunk open at the first look may be nearly done).
                fresh = sorted(k for k in held - seen if k[0] == done) if primed else []
                seen, primed = seen | held, True
                others = {k for k in chunk_claims(survivor, tuning["id"]) if k[0] == done}
                if fresh and others:
                    break
            time.sleep(0.02)
        chunk = fresh[-1]
        victim.kill9()
        killed_at = datetime.datetime.now(datetime.timezone.utc)
        # The chunk is still the dead worker's in the database: claimed (running,
        # under its lease), not done — killed mid-chunk, not after it.
        row = psql(args.database, "SELECT status, attempts FROM work_chunks WHERE job_id = "
                   f"'{tuning['id']}' AND round = {chunk[0]} AND chunk_index = {chunk[1]}")
        assert row == "running|1", (
            f"chunk {chunk} of the tuning job is {row!r} right after the SIGKILL, not running "
            "(the victim finished it between the log line and the kill)")
        after = api.get(f"/v1/tuning-jobs/{tuning['id']}")
        assert after["status"] == "running" and after["progress"]["generation"] < TUNING["generations"], after
        mates = sorted(k[1] for k in chunk_claims(survivor, tuning["id"]) if k[0] == chunk[0])
        role = "the job's coordinator" if victim is coordinator else "not the job's coordinator"
        log(f"SIGKILLed {victim.name} ({victim.pid}, {role}) "
            f"while it evaluated chunk {chunk[1]} of tuning generation {chunk[0] + 1} of {TUNING['generations']} "
            f"({after['progress']['generation']} stored) and {survivor.name} had claimed chunks {mates} of it; "
            f"{survivor.name} reclaims after the {LEASE_MS} ms lease")

        paths = [f"/v1/episodes/{i}" for i in episode_ids]
        finished = api.wait_all(paths + [f"/v1/tuning-jobs/{tuning['id']}"], timeout=600)
        episodes = [finished[p] for p in paths]
        tuned = finished[f"/v1/tuning-jobs/{tuning['id']}"]

        # Nothing lost.
        bad = [e for e in episodes if e["status"] != "completed"]
        assert not bad, f"{len(bad)} episodes did not complete, e.g. {bad[0]}"
        assert tuned["status"] == "completed", tuned
        assert tuned["progress"]["generation"] == TUNING["generations"], tuned
        counts = api.metrics()
        for kind, n in (("episode", EPISODES), ("tuning", 1)):
            for state, want in (("completed", n), ("failed", 0), ("queued", 0), ("running", 0)):
                got = metric(counts, "culdesac_jobs", kind=kind, state=state)
                assert got == want, f"culdesac_jobs{{kind={kind},state={state}}} = {got}, expected {want}"
        # Every job the dead worker held — started, not finished before it
        # died — was claimed again.
        by_id = {e["id"]: e for e in episodes}
        held = (jobs_in(victim, "episode started") - jobs_in(victim, "episode completed")) & set(by_id)
        for i in held:
            e = by_id[i]
            finished_before = datetime.datetime.fromisoformat(e["finished_at"].replace("Z", "+00:00")) <= killed_at
            assert e["attempts"] >= 2 or finished_before, f"episode {i} was on the killed worker: {e}"
        rerun = [i for i in held if by_id[i]["attempts"] >= 2]
        if lines_naming(victim, tuning["id"], "tuning started") and not lines_naming(victim, tuning["id"], "tuning completed"):
            assert tuned["attempts"] >= 2, f"the tuning job was on the killed worker: {tuned}"
        # The chunk the victim held was put back after its lease (by some
        # process's reaper: the API's or the survivor's) and evaluated again
        # by the survivor, as attempt 2.
        reclaimed = sum(metric(m, "culdesac_work_chunks_total", event="reclaimed")
                        for m in (api.metrics(), Api(f"http://{survivor.addr}").metrics()))
        assert reclaimed >= 1, f"no process reclaimed a work chunk ({reclaimed})"
        again = chunk_claims(survivor, tuning["id"]).get(chunk, [])
        assert max(again, default=0) >= 2, (
            f"{survivor.name} did not claim chunk {chunk} again after the kill (its claims: {again})")
        log(f"chunk {chunk} reclaimed ({reclaimed:.0f} chunk(s) reclaimed in all) and evaluated again by "
            f"{survivor.name} as attempt {max(again)}")
        attempts = sum(e["attempts"] for e in episodes)
        log(f"nothing lost: {EPISODES} episodes ({attempts} attempts; {len(held)} were on "
            f"{victim.name} when it died, {len(rerun)} re-run) and the tuning job "
            f"({tuned['attempts']} attempts) completed, none failed")
        for w in workers.values():
            log(f"  {w.name}: {len(jobs_in(w, 'episode completed'))} episodes completed, "
                f"tuning started {len(lines_naming(w, tuning['id'], 'tuning started'))}x, "
                f"generations stored {len(lines_naming(w, tuning['id'], 'generation stored'))}, "
                f"tuning chunks completed {len(lines_naming(w, tuning['id'], 'chunk completed'))}"
                + (" (SIGKILLed)" if w is victim else ""))

        results = ([episode_result(api, e) for e in episodes], tuning_result(api, tuned))
        assert survivor.stop() == 0, f"{survivor.name} did not drain cleanly:\n{tail(survivor.log)}"
        return results
    except Exception:
        for p in procs:
            print(f"--- {p.name} log ({p.log}) ---\n{tail(p.log)}", file=sys.stderr)
        raise
    finally:
        for p in procs:
            if p.popen.poll() is None:
                p.popen.kill()
                p.popen.wait()


def single_process(args):
    proc = Proc.start(
        "reference", args.bin,
        ["serve", "--listen", "127.0.0.1:0", "--database", os.path.join(args.work, "reference.db"), *ADMISSION],
        "listening on ", os.path.join(args.work, "reference.log"),
    )
    try:
        api = Api(f"http://{proc.addr}")
        tuning = api.post("/v1/tuning-jobs", TUNING)
        ids = [api.post("/v1/episodes", body)["id"] for body in episode_requests()]
        paths = [f"/v1/episodes/{i}" for i in ids]
        finished = api.wait_all(paths + [f"/v1/tuning-jobs/{tuning['id']}"], timeout=600)
        return ([episode_result(api, finished[p]) for p in paths],
                tuning_result(api, finished[f"/v1/tuning-jobs/{tuning['id']}"]))
    except Exception:
        print(f"--- reference log ---\n{tail(proc.log)}", file=sys.stderr)
        raise
    finally:
        proc.stop()


def main():
    # run.sh stops the driver with TERM: unwind, so every finally block stops its processes.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bin", required=True)
    parser.add_argument("--work", required=True)
    parser.add_argument("--database", required=True, help="the PostgreSQL URL, as the hosts reach it")
    parser.add_argument("--api", required=True, help="NAMESPACE=IP")
    parser.add_argument("--worker", action="append", required=True, help="NAME=NAMESPACE=IP (two or more)")
    parser.add_argument("--victim", choices=["coordinator", "helper"], default="coordinator",
                        help="kill the worker that coordinates the tuning job, or the other one")
    args = parser.parse_args()
    assert len(args.worker) >= 2, "two workers: one is killed, another finishes its work"

    started = time.monotonic()
    episodes, tuned = multi_host(args)
    log(f"multi-host run done in {time.monotonic() - started:.0f} s; now the same requests on one SQLite process")
    t0 = time.monotonic()
    ref_episodes, ref_tuned = single_process(args)
    log(f"single-process SQLite run done in {time.monotonic() - t0:.0f} s")

    differ = [i for i, (a, b) in enumerate(zip(episodes, ref_episodes)) if a != b]
    for i in differ[:3]:
        a, b = episodes[i], ref_episodes[i]
        keys = [k for k in a if a[k] != b.get(k)]
        print(f"episode {i} ({episode_requests()[i]}) differs in {keys}: {[(a[k], b.get(k)) for k in keys]}",
              file=sys.stderr)
    assert not differ, f"{len(differ)} of {EPISODES} episodes differ from the single-process SQLite run"
    for key in tuned:
        assert tuned[key] == ref_tuned[key], (
            f"tuning {key} differs from the single-process SQLite run:\n{tuned[key]}\n{ref_tuned[key]}")
    outcomes = {}
    for e in episodes:
        outcomes[e["outcome"]] = outcomes.get(e["outcome"], 0) + 1
    total = sum(e["trajectory_samples"] for e in episodes)
    log(f"equal to the single-process SQLite run: {EPISODES} episodes ({total} samples, outcomes "
        f"{outcomes}) and the tuning job (best fitness {tuned['result']['best_fitness']}, "
        f"{tuned['result']['evaluations']} evaluations, {len(tuned['generations'])} generations)")
    log(f"multi-host test passed in {time.monotonic() - started:.0f} s")


if __name__ == "__main__":
    main()
