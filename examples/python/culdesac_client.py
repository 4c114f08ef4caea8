"""A small culdesac client using only the Python standard library.

    client = Culdesac("http://127.0.0.1:8080")
    episode = client.run_episode(scenario_id="snail", seed=1)
    for sample in client.stream_trajectory(episode["id"]):   # SSE, live
        ...
    job = client.create_tuning_job(scenario_ids=["u"], population=4, generations=2, seed=1)
    for event, data in client.tuning_events(job["id"]):       # SSE
        ...

Units are SI and radians, angles counter-clockwise positive, as in the API.
"""

import json
import time
import urllib.error
import urllib.request


class ApiError(Exception):
    """An RFC 9457 problem returned by the server."""

    def __init__(self, status, problem):
        self.status = status
        self.problem = problem
        super().__init__(f"{status}: {problem.get('title')} — {problem.get('detail')}")


class Culdesac:
    def __init__(self, base_url, timeout=30.0):
        self.base = base_url.rstrip("/")
        self.timeout = timeout

    # -- plumbing -----------------------------------------------------------
    def _request(self, method, path, body=None, accept="application/json"):
        data = None if body is None else json.dumps(body).encode()
        req = urllib.request.Request(self.base + path, data=data, method=method)
        req.add_header("Accept", accept)
        if data is not None:
            req.add_header("Content-Type", "application/json")
        try:
            return urllib.request.urlopen(req, timeout=self.timeout)
        except urllib.error.HTTPError as e:
            raw = e.read()
            try:
                problem = json.loads(raw)
            except ValueError:
                problem = {"title": raw.decode(errors="replace")}
            raise ApiError(e.code, problem) from None

    def _json(self, method, path, body=None):
        with self._request(method, path, body) as resp:
            return json.loads(resp.read())

    def _sse(self, path):
        """Yields (event, data) pairs from a text/event-stream response."""
        with self._request("GET", path, accept="text/event-stream") as resp:
            event, data = "message", []
            for raw in resp:
                line = raw.decode().rstrip("\r\n")
                if line == "":
                    if data:
                        yield event, json.loads("\n".join(data))
                    event, data = "message", []
                elif line.startswith(":"):
                    continue  # keep-alive comment
                elif line.startswith("event:"):
                    event = line[6:].strip()
                elif line.startswith("data:"):
                    data.append(line[5:].lstrip())

    # -- the API --------------------------------------------------------------
    def health(self):
        with self._request("GET", "/healthz") as resp:
            return resp.status == 200

    def scenarios(self):
        return self._json("GET", "/v1/scenarios")

    def create_episode(self, **body):
        return self._json("POST", "/v1/episodes", body)

    def episode(self, episode_id):
        return self._json("GET", f"/v1/episodes/{episode_id}")

    def wait_episode(self, episode_id, timeout=120.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            ep = self.episode(episode_id)
            if ep["status"] in ("completed", "failed", "cancelled"):
                return ep
            time.sleep(0.1)
        raise TimeoutError(f"episode {episode_id} did not finish in {timeout} s")

    def run_episode(self, **body):
        return self.wait_episode(self.create_episode(**body)["id"])

    def trajectory(self, episode_id):
        return self._json("GET", f"/v1/episodes/{episode_id}/trajectory")

    def trajectory_ndjson(self, episode_id):
        with self._request("GET", f"/v1/episodes/{episode_id}/trajectory", accept="application/x-ndjson") as resp:
            return [json.loads(line) for line in resp if line.strip()]

    def stream_trajectory(self, episode_id):
        """Yields samples as the episode runs; returns the `end` event's data."""
        for event, data in self._sse(f"/v1/episodes/{episode_id}/trajectory"):
            if event == "sample":
                yield data
            elif event == "end":
                return data

    def plot_svg(self, episode_id):
        with self._request("GET", f"/v1/episodes/{episode_id}/plot.svg", accept="image/svg+xml") as resp:
            return resp.read().decode()

    def create_tuning_job(self, **body):
        return self._json("POST", "/v1/tuning-jobs", body)

    def tuning_job(self, job_id):
        return self._json("GET", f"/v1/tuning-jobs/{job_id}")

    def tuning_events(self, job_id):
        """Yields (event, data): `generation` events, then one final event."""
        for event, data in self._sse(f"/v1/tuning-jobs/{job_id}/events"):
            yield event, data
            if event in ("completed", "failed", "cancelled"):
                return

    def controller(self, controller_id):
        return self._json("GET", f"/v1/controllers/{controller_id}")
