"""A culdesac session over HTTP (open, delete) and its WebSocket (commands)."""

from __future__ import annotations

import json
import urllib.error
import urllib.request
from typing import Any

from websockets.sync.client import connect


class SessionError(RuntimeError):
    """A problem+json answer, or an error message on the WebSocket."""

    def __init__(self, problem: dict[str, Any]):
        self.problem = problem
        super().__init__(f"{problem.get('status')}: {problem.get('detail')}")


def _request(method: str, url: str, body: Any = None, key: str | None = None) -> dict[str, Any]:
    data = None if body is None else json.dumps(body).encode()
    request = urllib.request.Request(url, data=data, method=method)
    if data is not None:
        request.add_header("content-type", "application/json")
    if key:
        request.add_header("authorization", f"Bearer {key}")
    try:
        with urllib.request.urlopen(request, timeout=60) as response:
            return json.loads(response.read())
    except urllib.error.HTTPError as e:
        raise SessionError(json.loads(e.read() or b"{}")) from None


class Session:
    """One open session: ``step`` sends a command and returns the answer
    (``{"observation", "episode_id"?}``), ``batch`` several at once."""

    def __init__(self, url: str, request: dict[str, Any], api_key: str | None = None):
        self.url = url.rstrip("/")
        self.key = api_key
        self.view = _request("POST", f"{self.url}/v1/sessions", request, api_key)
        self.id = self.view["id"]
        self.observation = self.view["observation"]
        self.episode_id = self.view.get("episode_id")
        self.ws = None
        if self.view["status"] == "open":
            headers = {"authorization": f"Bearer {api_key}"} if api_key else None
            ws_url = self.url.replace("http", "ws", 1) + self.view["websocket"]
            self.ws = connect(ws_url, additional_headers=headers, max_size=2**22,
                              compression=None)

    @property
    def open(self) -> bool:
        return self.ws is not None and self.episode_id is None

    def _ask(self, message: dict[str, Any]) -> dict[str, Any]:
        if not self.open:
            raise RuntimeError("the session has ended")
        self.ws.send(json.dumps(message))
        answer = json.loads(self.ws.recv())
        if "error" in answer:
            raise SessionError(answer["error"])
        if answer.get("episode_id"):
            self.episode_id = answer["episode_id"]
            self.ws.close()
        return answer

    def step(self, v: float, omega: float) -> dict[str, Any]:
        answer = self._ask({"v": float(v), "omega": float(omega)})
        self.observation = answer["observation"]
        return answer

    def batch(self, commands: list[tuple[float, float]]) -> dict[str, Any]:
        answer = self._ask({"commands": [{"v": float(v), "omega": float(w)} for v, w in commands]})
        self.observation = answer["observations"][-1]
        return answer

    def close(self) -> None:
        """Ends the session; an open one is stored as a cancelled episode."""
        if self.ws is not None:
            self.ws.close()
        if self.episode_id is None:
            view = _request("DELETE", f"{self.url}/v1/sessions/{self.id}", None, self.key)
            self.episode_id = view.get("episode_id")
        self.ws = None
