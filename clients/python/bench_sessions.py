"""Throughput of sessions over the WebSocket, from Python (not a timed test).

    python bench_sessions.py URL [--steps N] [--concurrent K]

Measures, against a running server (release build), with the package's own
`Session` (the `websockets` sync client, what `CuldesacEnv` uses):

1. lock step: one session, one command per message, wait for each answer;
2. batch: one session, 256 commands per message;
3. concurrent: K sessions (default 16), each lock step on its own thread
   and socket, the total steps per second.

The world is a straight corridor 10 km long (two walls 3 m apart), the robot
driving along it at 0.4 m/s, so every step senses walls and no episode ends
before its step limit. Prints one line per mode; docs/BENCHMARKS.md records
them with the command and the machine's load (`uptime`).
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
import time

sys.path.insert(0, os.path.dirname(__file__))
from culdesac_gym.session import Session  # noqa: E402

CORRIDOR = {
    "name": "corridor",
    "world": {"obstacles": [
        {"type": "segment", "from": [-1, -1.5], "to": [9990, -1.5]},
        {"type": "segment", "from": [-1, 1.5], "to": [9990, 1.5]},
    ]},
    "start": {"x": 0, "y": 0, "theta": 0},
    "goal": {"x": 9990, "y": 0},
}


def open_session(url: str, steps: int) -> Session:
    return Session(url, {"scenario": CORRIDOR, "seed": 1, "max_steps": steps + 1,
                         "name": "bench"})


def lock_step(url: str, steps: int) -> float:
    s = open_session(url, steps)
    start = time.perf_counter()
    for _ in range(steps):
        s.step(0.4, 0.0)
    elapsed = time.perf_counter() - start
    s.close()
    return steps / elapsed


def batch(url: str, steps: int, size: int = 256) -> float:
    s = open_session(url, steps)
    start = time.perf_counter()
    done = 0
    while done < steps:
        n = min(size, steps - done)
        s.batch([(0.4, 0.0)] * n)
        done += n
    elapsed = time.perf_counter() - start
    s.close()
    return steps / elapsed


def concurrent(url: str, steps: int, k: int) -> float:
    sessions = [open_session(url, steps) for _ in range(k)]
    barrier = threading.Barrier(k + 1)

    def drive(s: Session) -> None:
        barrier.wait()
        for _ in range(steps):
            s.step(0.4, 0.0)

    threads = [threading.Thread(target=drive, args=(s,)) for s in sessions]
    for t in threads:
        t.start()
    barrier.wait()
    start = time.perf_counter()
    for t in threads:
        t.join()
    elapsed = time.perf_counter() - start
    for s in sessions:
        s.close()
    return k * steps / elapsed


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("url")
    p.add_argument("--steps", type=int, default=20_000)
    p.add_argument("--concurrent", type=int, default=16)
    a = p.parse_args()
    print(f"lock step, 1 session:   {lock_step(a.url, a.steps):9.0f} steps/s")
    print(f"batch of 256, 1 session: {batch(a.url, min(a.steps * 4, 99_000)):9.0f} steps/s")
    print(f"lock step, {a.concurrent} sessions: "
          f"{concurrent(a.url, a.steps // 4, a.concurrent):9.0f} steps/s in all")


if __name__ == "__main__":
    main()
