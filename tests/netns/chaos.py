#!/usr/bin/env python3
"""The chaos run (issue 28), on the hosts tests/netns/run.sh made.

An API process (`serve --workers 0`) and two `culdesac worker`s on their own
network namespaces, PostgreSQL on a fourth, a lease of LEASE_MS. While one
tuning job, one comparison and 200 episodes (in four waves of 50, so that
every fault meets running episodes) are worked on, in this order:

1. PostgreSQL is restarted (`pg_ctl restart -m fast`: every connection is
   terminated with 57P01, and refused until it is back);
2. worker w1 is SIGKILLed, and started again a second later;
3. worker w2's link is cut (its veth down) for 2.5 leases, then restored:
   its jobs are taken over meanwhile, and when it comes back its stale
   writes must land nowhere (fencing);
4. PostgreSQL is restarted again;
5. the API process is SIGKILLed and started again on the same address.

Then it checks that every accepted job completed exactly once:

- all 202 jobs `completed`, none `failed`, none left (`culdesac_jobs`);
- no job ran more than once plus once for each worker fault whose victim
  held it (read from the database just after the fault): the database's
  restarts and the API's cost no job an attempt;
- no result written twice: one trajectory per episode, its chunks gapless
  (one row per sequence number, as many as its samples need), one tuned
  controller for the tuning job, one generation event per generation;
- every result is bit-identical to a single-process SQLite run of the same
  requests: each episode's outcome, metrics and every field of every
  sample, the tuning job's result, progress, events and controller, the
  comparison's table.

It prints the counts: faults, how long the database was away, jobs re-run,
retries by reason (`culdesac_db_retries_total`), chunks reclaimed.
"""

import argparse
import json
import os
import re
import subprocess
import sys
import time
import urllib.error
import http.client

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "scripts"))
sys.path.insert(0, HERE)
from cluster import Api, Proc, metric, tail  # noqa: E402
from driver import ADMISSION, CONTROLLERS, WORLDS, episode_result, log, psql, tuning_result  # noqa: E402

LEASE_MS = 3000
WAVES, PER_WAVE = 4, 50
# Long enough to run through every fault (about a second a generation).
TUNING = {
    "scenario_ids": ["u", "snail"],
    "population": 32,
    "generations": 40,
    "seed": 29,
    "episode_seeds": [1, 2, 3, 4, 5, 6, 7, 8],
    "max_steps": 6000,
}
COMPARISON = {
    "scenario_ids": WORLDS,
    "controllers": [{"kind": k} for k in CONTROLLERS],
    "seeds": [1, 2, 3, 4],
    "max_steps": 8000,
}


def episode_requests():
    return [
        {
            "scenario_id": WORLDS[i % len(WORLDS)],
            "controller_id": CONTROLLERS[(i // len(WORLDS)) % len(CONTROLLERS)],
            "seed": (i * 104729) % 1013,
            "max_steps": 30000,
        }
        for i in range(WAVES * PER_WAVE)
    ]


class Patient(Api):
    """An API client that waits through a restarting API process: a refused or
    dropped connection is retried for up to two minutes. Only reads are sent
    while a fault may be under way (a POST cut off mid-way could have landed)."""

    def request(self, method, path, body=None, accept="application/json"):
        deadline = time.monotonic() + 120
        while True:
            try:
                return super().request(method, path, body, accept)
            except (urllib.error.URLError, ConnectionError, http.client.HTTPException, TimeoutError) as e:
                if method != "GET" or time.monotonic() > deadline:
                    raise
                log(f"  ({method} {path}: {e}; retrying)")
                time.sleep(0.5)


def owner_of(proc):
    """The process id `proc` (a worker) logged: its workers' `lease_owner`s start with it."""
    found = re.search(r"workers started process=\"?(\w+)", proc.log_text())
    assert found, f"{proc.name} logged no 'workers started' line"
    return found.group(1)


def held_by(database, proc):
    """What `proc` (a worker) holds now, by the database: its running jobs and work chunks."""
    chunks = psql(database, "SELECT count(*) FROM work_chunks WHERE status = 'running' "
                  f"AND lease_owner LIKE '{owner_of(proc)}-%'")
    return len(jobs_held(database, proc)), int(chunks)


def jobs_held(database, proc):
    """{job id: its attempts} of the jobs `proc` holds by the database. Read just after `proc` was
    killed or cut off, these are the jobs it can lose: nobody else can hold them until their lease
    runs out, and `proc` can renew none. A job is taken from it if a later attempt claims it; one
    whose lease no reaper took before `proc` came back (a cut shorter than a lease plus the reapers'
    wait) stays `proc`'s, which is allowed: the reaper, not the clock, takes a lease away."""
    owner = owner_of(proc)
    rows = psql(database, "SELECT id || ' ' || attempts FROM jobs WHERE status = 'running' "
                f"AND lease_owner LIKE '{owner}-%'")
    return {job: int(n) for job, n in (line.split() for line in rows.splitlines() if line)}


def holding(database, proc):
    """Waits (at most 20 s) until `proc` holds a job or a work chunk; returns what it holds."""
    deadline = time.monotonic() + 20
    while True:
        jobs, chunks = held_by(database, proc)
        if jobs + chunks > 0:
            return f"{jobs} jobs and {chunks} work chunks"
        assert time.monotonic() < deadline, f"{proc.name} never held a job or a work chunk"
        time.sleep(0.02)


def comparison_result(job):
    return {"status": job["status"], "results": job.get("results"), "error": job.get("error")}


def submit(api, wave):
    bodies = episode_requests()[wave * PER_WAVE:(wave + 1) * PER_WAVE]
    return [api.post("/v1/episodes", body)["id"] for body in bodies]


def timed(what, command):
    started = time.monotonic()
    subprocess.run(command, shell=True, check=True, capture_output=True)
    took = time.monotonic() - started
    log(f"{what} ({took:.1f} s)")
    return took


def wait_api(api):
    """Until the API answers and the database behind it does (200 from /readyz)."""
    deadline = time.monotonic() + 120
    while True:
        try:
            Api(api.base).request("GET", "/readyz")
            return
        except Exception:  # noqa: BLE001 - any failure means "not yet"
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


def retries(api_metrics):
    out = {}
    for (name, labels), value in api_metrics.items():
        if name == "culdesac_db_retries_total" and value:
            reason = dict(labels)["reason"]
            out[reason] = out.get(reason, 0) + value
    return out


def chaos(args):
    created = subprocess.run(
        ["ip", "netns", "exec", args.api_ns, args.bin, "keys", "create", "--database", args.database,
         "--name", "chaos", "--scope", "admin"],
        check=True, capture_output=True, text=True,
    )
    token = created.stdout.strip()
    procs = {}

    def start_api():
        procs["api"] = Proc.start(
            "api", args.bin,
            ["serve", "--listen", f"{args.api_ip}:8080", "--workers", "0", "--database", args.database,
             "--lease-ms", str(LEASE_MS), *ADMISSION],
            "listening on ", os.path.join(args.work, f"chaos-api-{len(starts)}.log"), netns=args.api_ns,
        )
        starts.append("api")

    def start_worker(name):
        ns, ip = args.workers[name]
        procs[name] = Proc.start(
            name, args.bin,
            ["worker", "--database", args.database, "--health-listen", f"{ip}:9090",
             "--lease-ms", str(LEASE_MS)],
            "health listening on ", os.path.join(args.work, f"chaos-{name}-{len(starts)}.log"), netns=ns,
        )
        starts.append(name)

    starts, db_away = [], []
    try:
        start_api()
        api = Patient(f"http://{procs['api'].addr}", token)
        tuning = api.post("/v1/tuning-jobs", TUNING)
        comparison = api.post("/v1/comparisons", COMPARISON)
        episodes = submit(api, 0)
        for name in args.workers:
            start_worker(name)
        log(f"chaos: API and workers {sorted(args.workers)} up; tuning job, comparison and "
            f"{len(episodes)} episodes queued; lease {LEASE_MS} ms")
        deadline = time.monotonic() + 120
        while api.get(f"/v1/tuning-jobs/{tuning['id']}")["progress"]["generation"] < 1:
            assert time.monotonic() < deadline, "the tuning job never stored a generation"
            time.sleep(0.1)

        # Each wave is submitted just before a fault, so that it meets
        # running episodes. 1. PostgreSQL restarted.
        episodes += submit(api, 1)
        db_away.append(timed("fault 1: PostgreSQL stopped (fast) and started", args.restart_db))
        wait_api(api)

        # 2. w1 SIGKILLed and restarted.
        episodes += submit(api, 2)
        victim = holding(args.database, procs["w1"])
        procs["w1"].kill9()
        log(f"fault 2: w1 SIGKILLed while it held {victim}")
        time.sleep(1)
        # Its leases stay recorded until they run out (a lease from now at
        # the latest); a commit it sent before it died has landed by now.
        killed_held = jobs_held(args.database, procs["w1"])
        start_worker("w1")
        log("  w1 started again")

        # 3. w2 cut off for longer than its lease.
        episodes += submit(api, 3)
        cut = 2.5 * LEASE_MS / 1000
        cut_off = holding(args.database, procs["w2"])
        subprocess.run(args.link_down, shell=True, check=True)
        log(f"fault 3: w2's link cut for {cut:.1f} s (the lease is {LEASE_MS / 1000:.0f} s) "
            f"while it held {cut_off}")
        time.sleep(0.3)
        cut_held = jobs_held(args.database, procs["w2"])
        time.sleep(cut - 0.3)
        subprocess.run(args.link_up, shell=True, check=True)
        log("  w2's link restored")

        # 4. PostgreSQL restarted again.
        time.sleep(0.5)
        db_away.append(timed("fault 4: PostgreSQL stopped (fast) and started again", args.restart_db))

        # 5. The API SIGKILLed and restarted.
        time.sleep(1)
        procs["api"].kill9()
        log("fault 5: the API process SIGKILLed")
        time.sleep(0.5)
        start_api()
        log("  the API process started again")
        wait_api(api)

        paths = ([f"/v1/episodes/{i}" for i in episodes]
                 + [f"/v1/tuning-jobs/{tuning['id']}", f"/v1/comparisons/{comparison['id']}"])
        finished = api.wait_all(paths, timeout=900)
        jobs = [finished[p] for p in paths]
        bad = [j for j in jobs if j["status"] != "completed"]
        assert not bad, f"{len(bad)} of {len(jobs)} jobs did not complete, e.g. {bad[0]}"
        counts = api.metrics()
        for kind, n in (("episode", len(episodes)), ("tuning", 1), ("comparison", 1)):
            for state, want in (("completed", n), ("failed", 0), ("queued", 0), ("running", 0)):
                got = metric(counts, "culdesac_jobs", kind=kind, state=state)
                assert got == want, f"culdesac_jobs{{kind={kind},state={state}}} = {got}, expected {want}"

        # Exactly once: nothing written twice.
        doubled = psql(args.database, "SELECT count(*) FROM (SELECT job_id FROM trajectories "
                       "GROUP BY job_id HAVING count(*) > 1) d")
        assert doubled == "0", f"{doubled} episodes have two trajectories"
        wrong = psql(args.database, """
            SELECT count(*) FROM jobs j JOIN trajectories t ON t.job_id = j.id
            WHERE j.kind = 'episode' AND (
                t.chunk_count <> (SELECT count(*) FROM trajectory_chunks c
                                  WHERE c.job_id = j.id AND c.attempt = t.attempt)
             OR t.chunk_count <> (SELECT COALESCE(max(seq), -1) + 1 FROM trajectory_chunks c
                                  WHERE c.job_id = j.id AND c.attempt = t.attempt)
             OR t.sample_count <> (SELECT COALESCE(sum(sample_count), 0) FROM trajectory_chunks c
                                   WHERE c.job_id = j.id AND c.attempt = t.attempt)
             OR t.attempt <> j.attempts
             OR EXISTS (SELECT 1 FROM trajectory_chunks c WHERE c.job_id = j.id AND c.attempt <> t.attempt))""")
        assert wrong == "0", f"{wrong} episodes have chunks that are not one gapless run of their last attempt"
        missing = psql(args.database, "SELECT count(*) FROM jobs j WHERE kind = 'episode' "
                       "AND NOT EXISTS (SELECT 1 FROM trajectories t WHERE t.job_id = j.id)")
        assert missing == "0", f"{missing} episodes have no trajectory"
        controllers = psql(args.database, "SELECT count(*) FROM controllers WHERE source::jsonb ->> "
                           f"'tuning_job' = '{tuning['id']}'")
        assert controllers == "1", f"the tuning job made {controllers} controllers"
        events = psql(args.database, "SELECT count(*) || ' ' || count(DISTINCT data::jsonb ->> 'generation') "
                      f"FROM job_events WHERE job_id = '{tuning['id']}' AND event_type = 'generation'")
        want = f"{TUNING['generations']} {TUNING['generations']}"
        assert events == want, f"the tuning job has generation events {events!r}, expected {want!r}"

        attempts = {j["id"]: j["attempts"] for j in jobs}
        # Only the two worker faults cost attempts: a job ran once, plus at
        # most once for each worker fault whose victim held it. The
        # PostgreSQL restarts and the API's restart cost none.
        held = [killed_held, cut_held]
        unexplained = {i: (a, 1 + sum(i in h for h in held)) for i, a in attempts.items()
                       if a > 1 + sum(i in h for h in held)}
        assert not unexplained, (f"{len(unexplained)} jobs ran more times than the worker faults explain "
                                 f"(attempts, at most): {dict(list(unexplained.items())[:5])}")
        taken = [{i for i, a in h.items() if attempts[i] > a} for h in held]
        kept = sum(len(h) - len(t) for h, t in zip(held, taken))
        rerun = sum(1 for a in attempts.values() if a > 1)
        reasons = {}
        metrics_of = [Api(f"http://{procs[n].addr}").metrics() for n in ("w1", "w2")] + [counts]
        reclaimed = sum(metric(m, "culdesac_work_chunks_total", event="reclaimed") for m in metrics_of)
        for m in metrics_of:
            for reason, n in retries(m).items():
                reasons[reason] = reasons.get(reason, 0) + int(n)
        log(f"chaos counts: {len(jobs)} jobs accepted ({len(episodes)} episodes, 1 tuning job of "
            f"{TUNING['generations']} generations, 1 comparison of {len(WORLDS) * len(CONTROLLERS)} cells); "
            f"{len(jobs)} completed, 0 failed, 0 written twice; 5 faults (PostgreSQL away "
            f"{' s and '.join(f'{t:.1f}' for t in db_away)} s; w1 SIGKILLed; w2 cut off {cut:.1f} s; "
            f"the API SIGKILLed); {rerun} jobs ran more than once (at most {max(attempts.values())} "
            f"attempts: tuning {attempts[tuning['id']]}, comparison {attempts[comparison['id']]}; "
            f"the victims held {len(killed_held)} and {len(cut_held)} jobs, {kept} kept their lease); "
            f"{reclaimed:.0f} work chunks reclaimed; retries counted by the live processes: "
            f"{dict(sorted(reasons.items()))} (not counting the processes SIGKILLed)")
        results = ([episode_result(api, j) for j in jobs[:len(episodes)]],
                   tuning_result(api, finished[f"/v1/tuning-jobs/{tuning['id']}"]),
                   comparison_result(finished[f"/v1/comparisons/{comparison['id']}"]))
        for name in ("w1", "w2"):
            assert procs[name].stop() == 0, f"{name} did not drain cleanly:\n{tail(procs[name].log)}"
        # What w2 held when it was cut off was taken over (the SQL and the
        # comparison with SQLite say nothing was written twice or wrong); w2
        # says, for each job it lost, how that job ended there: a write or
        # heartbeat refused for its replaced lease token ("lease lost"), a
        # write given up after the retry budget, or one dropped at its
        # shutdown (a write stuck on the cut link can outlive the run's
        # checks: TCP retransmits back off). A job it never started was
        # claimed in a commit whose answer the cut lost: then a claim failed.
        log_text = procs["w2"].log_text().splitlines()
        ended = ("lease lost", "stayed away past the retry budget", "stopped without writing")
        silent, unstarted = [], []
        for job_id in taken[1]:
            lines = [line for line in log_text if job_id in line]
            if not lines:
                unstarted.append(job_id)
            elif not any(e in line for line in lines for e in ended):
                silent.append(job_id)
        assert not silent, f"w2 lost jobs {silent} to its cut, yet logged nothing of how they ended there"
        assert not unstarted or any("claim failed" in line for line in log_text), \
            f"w2 held jobs {unstarted} by the database but never started them, and no claim failed"
        log(f"  w2 after its cut: {len(taken[1])} of the {len(cut_held)} jobs it held were taken over "
            f"({len(unstarted)} of them claimed in a commit whose answer the cut lost); each ended there "
            "without a write")
        return results
    except Exception:
        for name, p in procs.items():
            print(f"--- {name} log ({p.log}) ---\n{tail(p.log, 60)}", file=sys.stderr)
        raise
    finally:
        for p in procs.values():
            if p.popen.poll() is None:
                p.popen.kill()
                p.popen.wait()


def single_process(args):
    proc = Proc.start(
        "reference", args.bin,
        ["serve", "--listen", "127.0.0.1:0", "--database", os.path.join(args.work, "chaos-reference.db"),
         *ADMISSION],
        "listening on ", os.path.join(args.work, "chaos-reference.log"),
    )
    try:
        api = Api(f"http://{proc.addr}")
        tuning = api.post("/v1/tuning-jobs", TUNING)
        comparison = api.post("/v1/comparisons", COMPARISON)
        ids = [api.post("/v1/episodes", body)["id"] for body in episode_requests()]
        paths = ([f"/v1/episodes/{i}" for i in ids]
                 + [f"/v1/tuning-jobs/{tuning['id']}", f"/v1/comparisons/{comparison['id']}"])
        finished = api.wait_all(paths, timeout=900)
        return ([episode_result(api, finished[p]) for p in paths[:len(ids)]],
                tuning_result(api, finished[paths[-2]]),
                comparison_result(finished[paths[-1]]))
    except Exception:
        print(f"--- reference log ---\n{tail(proc.log)}", file=sys.stderr)
        raise
    finally:
        proc.stop()


def main():
    import signal

    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bin", required=True)
    parser.add_argument("--work", required=True)
    parser.add_argument("--database", required=True, help="the PostgreSQL URL, as the hosts reach it")
    parser.add_argument("--api", required=True, help="NAMESPACE=IP")
    parser.add_argument("--worker", action="append", required=True, help="NAME=NAMESPACE=IP (w1 and w2)")
    parser.add_argument("--restart-db", required=True, help="a shell command that restarts PostgreSQL")
    parser.add_argument("--link-down", required=True, help="a shell command that cuts w2's link")
    parser.add_argument("--link-up", required=True, help="a shell command that restores it")
    args = parser.parse_args()
    args.api_ns, args.api_ip = args.api.split("=")
    args.workers = {name: (ns, ip) for name, ns, ip in (w.split("=") for w in args.worker)}
    assert sorted(args.workers) == ["w1", "w2"], args.workers

    started = time.monotonic()
    episodes, tuned, compared = chaos(args)
    log(f"chaos run done in {time.monotonic() - started:.0f} s; now the same requests on one SQLite process")
    ref_episodes, ref_tuned, ref_compared = single_process(args)
    differ = [i for i, (a, b) in enumerate(zip(episodes, ref_episodes)) if a != b]
    for i in differ[:3]:
        a, b = episodes[i], ref_episodes[i]
        keys = [k for k in a if a[k] != b.get(k)]
        print(f"episode {i} differs in {keys}: {[(a[k], b.get(k)) for k in keys]}", file=sys.stderr)
    assert not differ, f"{len(differ)} of {len(episodes)} episodes differ from the single-process SQLite run"
    for key in tuned:
        assert tuned[key] == ref_tuned[key], f"tuning {key} differs from the single-process SQLite run"
    assert compared == ref_compared, "the comparison differs from the single-process SQLite run"
    log(f"chaos: every result equals the single-process SQLite run ({len(episodes)} episodes, the tuning "
        f"job, the comparison's {len(compared['results'])} rows); passed in {time.monotonic() - started:.0f} s")


if __name__ == "__main__":
    main()
