"""Real culdesac processes and their HTTP API, from the standard library.

Shared by the scripts that run more than one process on one database: the
multi-host test in network namespaces (`tests/netns/driver.py`) and the
scaling measurement (`benches/scaling.py`). Nothing here knows about
namespaces beyond a command prefix (`ip netns exec NAME`).

- `Proc.start` runs `culdesac ARGS…` (optionally inside a namespace), waits
  for the stdout line that names its address (`listening on ADDR`, `health
  listening on ADDR`), sends stderr to a log file and keeps stdout drained.
- `Api` calls the HTTP API with an optional bearer key; admission answers
  that ask to come back later (429, 503 with `Retry-After`) are retried.
- `sse` reads a server-sent event stream to its end.
- `metrics` parses Prometheus text into `{(name, labels): value}`.
"""

import json
import os
import re
import signal
import subprocess
import threading
import time
import urllib.error
import urllib.request

FINISHED = ("completed", "failed", "cancelled")


class Proc:
    """One running culdesac process."""

    def __init__(self, name, popen, addr, log):
        self.name, self.popen, self.addr, self.log = name, popen, addr, log

    @classmethod
    def start(cls, name, binary, args, prefix, log, netns=None, timeout=60, env=None):
        argv = ([] if netns is None else ["ip", "netns", "exec", netns]) + [binary] + list(args)
        err = open(log, "wb")
        popen = subprocess.Popen(
            argv, stdout=subprocess.PIPE, stderr=err, stdin=subprocess.DEVNULL,
            env=None if env is None else {**os.environ, **env},
        )
        err.close()
        found, lines = [], []

        def read():
            for raw in popen.stdout:
                line = raw.decode(errors="replace").rstrip("\n")
                lines.append(line)
                if not found and line.startswith(prefix):
                    found.append(line[len(prefix):])

        threading.Thread(target=read, daemon=True).start()
        deadline = time.monotonic() + timeout
        while not found:
            if popen.poll() is not None or time.monotonic() > deadline:
                popen.kill()
                raise RuntimeError(
                    f"{name}: {' '.join(argv)} did not print {prefix!r} "
                    f"(exit {popen.poll()}); stdout {lines}; log {log}:\n{tail(log)}"
                )
            time.sleep(0.05)
        return cls(name, popen, found[0], log)

    @property
    def pid(self):
        return self.popen.pid

    def kill9(self):
        """SIGKILL, as a power cut: nothing is handed back."""
        os.kill(self.popen.pid, signal.SIGKILL)
        self.popen.wait()

    def stop(self, timeout=30):
        """SIGTERM (a graceful drain), then SIGKILL if it does not exit."""
        if self.popen.poll() is not None:
            return self.popen.returncode
        self.popen.send_signal(signal.SIGTERM)
        try:
            return self.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            self.popen.kill()
            return self.popen.wait()

    def log_text(self):
        with open(self.log, encoding="utf-8", errors="replace") as f:
            return f.read()


def tail(path, n=40):
    try:
        with open(path, encoding="utf-8", errors="replace") as f:
            return "".join(f.readlines()[-n:])
    except OSError:
        return "(no log)"


class HttpError(Exception):
    def __init__(self, method, url, status, body):
        super().__init__(f"{method} {url}: {status} {body[:500]!r}")
        self.status, self.body = status, body


class Api:
    """The HTTP API at `base` (`http://host:port`), as `token`'s caller."""

    def __init__(self, base, token=None, timeout=60):
        self.base, self.token, self.timeout = base.rstrip("/"), token, timeout

    def request(self, method, path, body=None, accept="application/json"):
        url = self.base + path
        data = None if body is None else json.dumps(body).encode()
        headers = {"accept": accept}
        if data is not None:
            headers["content-type"] = "application/json"
        if self.token:
            headers["authorization"] = f"Bearer {self.token}"
        for attempt in range(100):
            req = urllib.request.Request(url, data=data, method=method, headers=headers)
            try:
                with urllib.request.urlopen(req, timeout=self.timeout) as r:
                    return r.status, r.read()
            except urllib.error.HTTPError as e:
                payload = e.read()
                if e.code in (429, 503) and attempt < 99:
                    time.sleep(min(float(e.headers.get("retry-after") or 1), 5))
                    continue
                raise HttpError(method, url, e.code, payload) from None
        raise AssertionError("unreachable")

    def get(self, path):
        return json.loads(self.request("GET", path)[1])

    def post(self, path, body):
        status, payload = self.request("POST", path, body)
        if status != 202 and status != 201:
            raise HttpError("POST", self.base + path, status, payload)
        return json.loads(payload)

    def wait_finished(self, path, timeout=600, poll=0.2):
        deadline = time.monotonic() + timeout
        while True:
            job = self.get(path)
            if job["status"] in FINISHED:
                return job
            if time.monotonic() > deadline:
                raise TimeoutError(f"{path} still {job['status']} after {timeout} s: {job}")
            time.sleep(poll)

    def wait_all(self, paths, timeout=600, poll=0.25):
        """Waits until every job in `paths` has finished; returns them by path."""
        done, pending = {}, list(paths)
        deadline = time.monotonic() + timeout
        while pending:
            still = []
            for path in pending:
                job = self.get(path)
                if job["status"] in FINISHED:
                    done[path] = job
                else:
                    still.append(path)
            pending = still
            if pending:
                if time.monotonic() > deadline:
                    raise TimeoutError(f"{len(pending)} jobs unfinished after {timeout} s, e.g. {pending[0]}")
                time.sleep(poll)
        return done

    def sse(self, path):
        return sse(self, path)

    def metrics(self, path="/metrics"):
        return parse_metrics(self.request("GET", path, accept="text/plain")[1].decode())


def sse(api, path):
    """The events of a stream that ends (a finished job's replay): `[(event, id, data)]`."""
    status, payload = api.request("GET", path, accept="text/event-stream")
    events, event, ident, data = [], None, None, []
    for line in payload.decode().split("\n"):
        if line == "":
            if event is not None or data:
                events.append((event or "message", ident, "\n".join(data)))
            event, ident, data = None, None, []
        elif line.startswith(":"):
            continue
        else:
            field, _, value = line.partition(":")
            value = value[1:] if value.startswith(" ") else value
            if field == "event":
                event = value
            elif field == "id":
                ident = value
            elif field == "data":
                data.append(value)
    return events


METRIC = re.compile(r"^([a-zA-Z_:][a-zA-Z0-9_:]*)(\{[^}]*\})?\s+(\S+)")


def parse_metrics(text):
    out = {}
    for line in text.splitlines():
        m = METRIC.match(line)
        if m:
            labels = tuple(sorted(re.findall(r'(\w+)="([^"]*)"', m.group(2) or "")))
            out[(m.group(1), labels)] = float(m.group(3))
    return out


def metric(parsed, name, **labels):
    """The sum of `name` over the series whose labels include `labels`."""
    want = set(labels.items())
    return sum(v for (n, ls), v in parsed.items() if n == name and want <= set(ls))
