#!/usr/bin/env python3
"""Scaling out, measured (issue 13 item 6): a script, not a timed test.

    python3 benches/scaling.py [--bin target/release/culdesac] [--quick]
        [--backends sqlite,postgres] [--workers 1,2,3] [--chunk-genomes N]

For each backend (a fresh SQLite file, a fresh PostgreSQL database on
`--postgres`, default the machine's 127.0.0.1:5432) and each worker count N,
it starts one `culdesac serve --workers 0` (the API) and N `culdesac worker`
processes on loopback, runs a fixed workload through the API, reads the
counts and the server's own timestamps from the API, stops the processes
and prints one Markdown table:

- tuning evaluations per second (an evaluation: one genome on every
  training world and seed, as the jobs' `result.evaluations` count them),
  for ONE tuning job and for JOBS jobs submitted at once, first `created_at`
  to last `finished_at`. Each worker process evaluates with a rayon pool of
  `--tuning-threads` threads (default 1, so N workers have N threads).
  With fan-out, each generation's evaluations are work chunks of
  `--chunk-genomes` genomes that every worker claims, so one job spreads
  over all N workers (a binary without fan-out runs one job on one worker);
- the scheduling overhead per unit of work a worker claims and stores (a
  work chunk, ceil(population / chunk genomes) of them per generation; a
  generation for a binary without fan-out): the mean time between the
  1-worker, 1-job run's generations (its `generation stored` log lines)
  minus the same in `culdesac tune --threads 1` on the same problem (the
  same GA, no store), and the same for the worker's CPU, divided by the
  units per generation; and how long the job waited for its claim
  (`created_at` to `started_at`: on SQLite a worker process learns of new
  jobs by its 500 ms poll, on PostgreSQL by NOTIFY);
- episodes per second through the one API process: EPISODES short episodes
  submitted by 8 client threads while the workers run, first `created_at`
  to last `finished_at`.

`--chunk-genomes N` is passed to every process whose `--help` lists the
flag (it refuses to run if none does); without it, a binary with fan-out
uses its default (4), which the overhead line assumes.
`--quick` is a tiny workload (CI runs it so the script cannot rot; its
numbers mean nothing). Run the real one under `nice -n 10` and quote the
machine: on 2 cores, no worker count can give more than about 2x.
"""

import argparse
import concurrent.futures
import datetime
import math
import os
import subprocess
import sys
import tempfile
import time
import uuid

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "scripts"))
from cluster import Api, Proc, tail  # noqa: E402

# The binary's default `--chunk-genomes` (culdesac::config::DEFAULT_CHUNK_GENOMES).
DEFAULT_CHUNK_GENOMES = 4
ADMISSION = [
    "--quota-active-jobs", "0", "--rate-limit-per-key", "0", "--rate-limit-per-address", "0",
    "--episode-queue", "100000", "--tuning-queue", "1000",
]


def workload(quick):
    tuning = {
        "scenario_ids": ["u", "snail"],
        "population": 8 if quick else 24,
        "generations": 2 if quick else 8,
        "episode_seeds": [1] if quick else [1, 2],
        "max_steps": 3000 if quick else 6000,
    }
    return tuning, (1 if quick else 3), (20 if quick else 400)


def when(stamp):
    return datetime.datetime.fromisoformat(stamp.replace("Z", "+00:00"))


def span(jobs):
    return (max(when(j["finished_at"]) for j in jobs) - min(when(j["created_at"]) for j in jobs)).total_seconds()


def accepts(binary, command, flag):
    out = subprocess.run([binary, command, "--help"], capture_output=True, text=True).stdout
    return flag in out


class Backend:
    """A fresh database per measurement."""

    def __init__(self, kind, work, postgres):
        self.kind, self.work, self.postgres = kind, work, postgres
        self.made = []

    def fresh(self):
        if self.kind == "sqlite":
            return os.path.join(self.work, f"scaling-{uuid.uuid4().hex[:8]}.db")
        name = f"culdesac_scaling_{uuid.uuid4().hex[:12]}"
        self.psql(f"CREATE DATABASE {name}")
        self.made.append(name)
        base = self.postgres.rsplit("/", 1)[0]
        return f"{base}/{name}"

    def psql(self, sql):
        subprocess.run(["psql", "-q", self.postgres, "-c", sql], check=True)

    def drop_all(self):
        for name in self.made:
            self.psql(f"DROP DATABASE IF EXISTS {name} WITH (FORCE)")
        self.made = []


class Cluster:
    """One API process and N worker processes on one database, on loopback."""

    def __init__(self, args, database, workers, label):
        self.procs = []
        try:
            self.api_proc = self.start(args, "api", ["serve", "--listen", "127.0.0.1:0", "--workers", "0",
                                                     "--database", database, *ADMISSION, *args.serve_extra],
                                       "listening on ", label)
            self.api = Api(f"http://{self.api_proc.addr}")
            for i in range(workers):
                self.start(args, f"worker{i + 1}",
                           ["worker", "--database", database, "--health-listen", "127.0.0.1:0",
                            "--tuning-threads", str(args.tuning_threads),
                            "--episode-workers", str(args.episode_workers), *args.worker_extra],
                           "health listening on ", label)
        except BaseException:
            self.stop()
            raise

    def start(self, args, name, argv, prefix, label):
        proc = Proc.start(name, args.bin, argv, prefix, os.path.join(args.work, f"{label}-{name}.log"))
        self.procs.append(proc)
        return proc

    def stop(self):
        for p in self.procs:
            if p.stop() not in (0, None):
                print(f"warning: {p.name} exited {p.popen.returncode}:\n{tail(p.log)}", file=sys.stderr)


def tuning_run(api, config, jobs):
    ids = [api.post("/v1/tuning-jobs", {**config, "seed": 100 + j})["id"] for j in range(jobs)]
    done = api.wait_all([f"/v1/tuning-jobs/{i}" for i in ids], timeout=3600, poll=0.1)
    bad = [j for j in done.values() if j["status"] != "completed"]
    assert not bad, bad
    evaluations = sum(j["result"]["evaluations"] for j in done.values())
    first = min(done.values(), key=lambda j: when(j["created_at"]))
    wait = (when(first["started_at"]) - when(first["created_at"])).total_seconds()
    return evaluations, span(list(done.values())), wait, first["id"]


def episode_run(api, n):
    bodies = [{"scenario_id": "u", "seed": i, "max_steps": 500} for i in range(n)]
    with concurrent.futures.ThreadPoolExecutor(8) as pool:
        ids = list(pool.map(lambda b: api.post("/v1/episodes", b)["id"], bodies))
    done = api.wait_all([f"/v1/episodes/{i}" for i in ids], timeout=3600, poll=0.2)
    assert all(j["status"] == "completed" for j in done.values())
    return n, span(list(done.values()))


def cli_tuning(args, config):
    """The same GA with no store and no scheduling: `culdesac tune --threads 1`.

    Returns the gaps between its generations (from its `generation k/G` lines on
    stderr, timed as they arrive), as `generation_gaps` does for a worker, and
    the CPU seconds it used."""
    out = os.path.join(args.work, f"cli-{uuid.uuid4().hex[:8]}.json")
    argv = [args.bin, "tune", "--builtin", ",".join(config["scenario_ids"]),
            "--population", str(config["population"]), "--generations", str(config["generations"]),
            "--seed", "100", "--episode-seeds", ",".join(map(str, config["episode_seeds"])),
            "--max-steps", str(config["max_steps"]), "--out", out, "--threads", "1"]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    stamps = [time.perf_counter() for line in proc.stderr if line.startswith("generation ")]
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        sys.exit(f"{' '.join(argv)} failed")
    return [b - a for a, b in zip(stamps, stamps[1:])], usage.ru_utime + usage.ru_stime


def cpu_seconds(pid):
    """User plus system CPU time a running process has used (/proc/PID/stat)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def generation_gaps(procs, job_id):
    """Seconds between a job's `generation stored` log lines (any worker's)."""
    stamps = []
    for p in procs:
        for line in p.log_text().splitlines():
            if "generation stored" in line and f"job_id={job_id}" in line:
                stamps.append(when(line.split()[0]))
    stamps.sort()
    return [(b - a).total_seconds() for a, b in zip(stamps, stamps[1:])]


def mean(xs):
    return sum(xs) / len(xs) if xs else float("nan")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bin", default="target/release/culdesac")
    parser.add_argument("--backends", default="sqlite,postgres")
    parser.add_argument("--workers", default="1,2,3", help="worker process counts")
    parser.add_argument("--postgres", default=os.environ.get("CULDESAC_TEST_POSTGRES",
                                                             "postgres://root@127.0.0.1:5432/postgres"),
                        help="a database to connect to for CREATE DATABASE")
    parser.add_argument("--tuning-threads", type=int, default=1, help="per worker process")
    parser.add_argument("--episode-workers", type=int, default=2, help="per worker process")
    parser.add_argument("--chunk-genomes", type=int)
    parser.add_argument("--repeat", type=int, help="runs of each measurement; the best is kept (default 3, --quick 1)")
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    args.bin = os.path.abspath(args.bin)
    counts = [int(n) for n in args.workers.split(",")]
    kinds = args.backends.split(",")
    args.repeat = args.repeat or (1 if args.quick else 3)
    if args.quick:
        counts = counts[:2]
    config, jobs, episodes = workload(args.quick)

    args.serve_extra, args.worker_extra = [], []
    if args.chunk_genomes is not None:
        flag = ["--chunk-genomes", str(args.chunk_genomes)]
        serve_ok, worker_ok = accepts(args.bin, "serve", "--chunk-genomes"), accepts(args.bin, "worker", "--chunk-genomes")
        if not (serve_ok or worker_ok):
            sys.exit(f"{args.bin} accepts no --chunk-genomes (fan-out not in this binary)")
        args.serve_extra, args.worker_extra = (flag if serve_ok else []), (flag if worker_ok else [])
    chunk_genomes = args.chunk_genomes
    if chunk_genomes is None and accepts(args.bin, "worker", "--chunk-genomes"):
        chunk_genomes = DEFAULT_CHUNK_GENOMES
    per_generation = 1 if chunk_genomes is None else math.ceil(config["population"] / chunk_genomes)
    unit = "generation" if chunk_genomes is None else f"chunk of {chunk_genomes} genomes"

    rows, overheads = {}, {}
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="culdesac-scaling.") as work:
        args.work = work
        cli = [cli_tuning(args, config) for _ in range(args.repeat)]
        cli_gap, cli_cpu = min(mean(g) for g, _ in cli), min(c for _, c in cli)
        for kind in kinds:
            backend = Backend(kind, work, args.postgres)
            try:
                for n in counts:
                    cluster = Cluster(args, backend.fresh(), n, f"{kind}-{n}")
                    workers = cluster.procs[1:]
                    best = [0.0, 0.0, 0.0]
                    try:
                        for _ in range(args.repeat):
                            cpu = sum(cpu_seconds(w.pid) for w in workers)
                            one = tuning_run(cluster.api, config, 1)
                            cpu = sum(cpu_seconds(w.pid) for w in workers) - cpu
                            many = tuning_run(cluster.api, config, jobs) if jobs > 1 else one
                            eps = episode_run(cluster.api, episodes)
                            rates = [one[0] / one[1], many[0] / many[1], eps[0] / eps[1]]
                            best = [max(b, r) for b, r in zip(best, rates)]
                            if n == 1:
                                gap = mean(generation_gaps(workers, one[3]))
                                old = overheads.get(kind, (math.inf, math.inf, math.inf))
                                overheads[kind] = (min(old[0], gap), min(old[1], cpu), min(old[2], one[2]))
                    finally:
                        cluster.stop()
                    rows[(kind, n)] = best
                    print(f"  {kind}, {n} workers: tuning 1 job {best[0]:.0f} evals/s, {jobs} jobs {best[1]:.0f} "
                          f"evals/s, episodes {best[2]:.1f}/s", file=sys.stderr, flush=True)
            finally:
                backend.drop_all()

    print(f"\nbinary {args.bin}; tuning: {config['population']} genomes x {config['generations']} generations x "
          f"{len(config['scenario_ids'])} worlds ({','.join(config['scenario_ids'])}) x "
          f"{len(config['episode_seeds'])} seeds, <= {config['max_steps']} steps; "
          f"{args.tuning_threads} tuning thread(s) per worker; "
          f"{'no fan-out' if chunk_genomes is None else f'{chunk_genomes} genomes per work chunk'}; "
          f"{episodes} episodes (u, <= 500 steps), "
          f"{args.episode_workers} episode loops per worker; {os.cpu_count()} CPUs, load average "
          f"{load_before:.1f} before and {os.getloadavg()[0]:.1f} after\n")
    print(f"Evaluations/s of 1 tuning job, of {jobs} submitted at once, and episodes/s through one API process; "
          "in brackets, relative to the first row.\n")
    columns = [("1 job", 0), (f"{jobs} jobs", 1), ("episodes/s", 2)]
    print("| worker processes | " + " | ".join(f"{title}: {kind}" for title, _ in columns for kind in kinds) + " |")
    print("|---" * (1 + len(columns) * len(kinds)) + "|")
    for n in counts:
        cells = []
        for _, c in columns:
            for kind in kinds:
                rate, first = rows[(kind, n)][c], rows[(kind, counts[0])][c]
                cells.append(f"{rate:.1f} ({rate / first:.2f}x)" if c == 2 else f"{rate:.0f} ({rate / first:.2f}x)")
        print(f"| {n} | " + " | ".join(cells) + " |")
    generations = config["generations"]
    print(f"\nBest of {args.repeat} runs each. On 1 thread, generations came {cli_gap * 1000:.0f} ms apart "
          f"(after the first) and used {cli_cpu / generations * 1000:.0f} ms of CPU each (on average) in "
          "`culdesac tune` (no store, no scheduling; its CPU includes starting up); on 1 worker process:")
    for kind, (gap, cpu, wait) in overheads.items():
        print(f"- {kind}: {gap * 1000:.0f} ms apart, {cpu / generations * 1000:.0f} ms of the worker's CPU, so "
              f"{(gap - cli_gap) / per_generation * 1000:.0f} ms and "
              f"{(cpu - cli_cpu) / generations / per_generation * 1000:.0f} ms of CPU of scheduling per {unit}; "
              f"the job's claim came {wait * 1000:.0f} ms after its submission.")


if __name__ == "__main__":
    main()
