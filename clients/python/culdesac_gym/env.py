"""``CuldesacEnv``: the Gymnasium face of a culdesac session.

Observation (``Box``, float32, shape 12):

====  =========================================================================
0–7   the eight sonar ranges S0 (left) … S7 (right), metres, in
      ``[0, sensing_range]``; no echo within the clip reads as
      ``sensing_range``
8     distance to the goal, metres, ``[0, 28285]`` (worlds lie within ±10 000 m)
9     bearing of the goal relative to the heading, radians, ``[-pi, pi]``
10    the linear speed of the last cycle, m/s, ``[-max_speed, max_speed]``
11    the turn rate of the last cycle, rad/s, ``[-max_turn_rate, max_turn_rate]``
====  =========================================================================

Action (``Box``, float32, shape 2): ``(v, omega)``, m/s and rad/s, within the
robot's speed and turn-rate limits. The server applies the robot's limits as
it does to a built-in controller (speeds clamped, then reached at most at the
acceleration limits), so the action is what is *wanted*, the observation's
10–11 what happened.

Episode end: ``reached_goal`` and ``collision`` terminate; ``stall`` and
``limit_cycle`` (the server's detectors) terminate too; ``timeout`` (the step
limit) truncates.

Reward (:func:`default_reward`, replace it with ``reward_fn``):
``10 × (previous − current goal distance) − 0.01`` per step, plus ``+100`` on
``reached_goal``, ``−100`` on ``collision``, ``−50`` on ``stall`` or
``limit_cycle``, nothing extra on ``timeout``. ``reward_fn(previous, action,
observation, outcome)`` receives the server's observation dicts (see
``docs/SESSIONS.md``), the action array and the outcome string or ``None``.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Optional

import gymnasium as gym
import numpy as np

from .session import Session

#: Every outcome, and whether it terminates (else it truncates).
OUTCOMES = {
    "reached_goal": True,
    "collision": True,
    "stall": True,
    "limit_cycle": True,
    "timeout": False,
}

#: Coordinates are within ±10 000 m (the server's world limits), so no goal
#: is farther than this.
GOAL_DISTANCE_MAX = 28_285.0

Reward = Callable[[dict, np.ndarray, dict, Optional[str]], float]


def default_reward(previous: dict, action: np.ndarray, observation: dict,
                   outcome: Optional[str]) -> float:
    """Progress toward the goal, a small time cost, and the outcome's bonus."""
    reward = 10.0 * (previous["goal_distance"] - observation["goal_distance"]) - 0.01
    reward += {"reached_goal": 100.0, "collision": -100.0, "stall": -50.0,
               "limit_cycle": -50.0}.get(outcome or "", 0.0)
    return reward


class CuldesacEnv(gym.Env):
    """Each ``reset()`` opens a session (a new episode on the server), each
    ``step()`` is one control cycle over its WebSocket; an ended session is
    stored on the server as an episode (``info["episode_id"]``)."""

    metadata = {"render_modes": []}

    def __init__(self, url: str = "http://127.0.0.1:8080", scenario_id: str | None = "u",
                 scenario: dict | None = None, robot: dict | None = None,
                 max_steps: int = 3000, sensing_range: float | None = None,
                 name: str = "gymnasium", api_key: str | None = None,
                 reward_fn: Reward = default_reward,
                 max_speed: float = 1.0, max_turn_rate: float = math.radians(100.0)):
        super().__init__()
        self.url = url
        self.request: dict[str, Any] = {"max_steps": max_steps, "name": name}
        if scenario is not None:
            self.request["scenario"] = scenario
        else:
            self.request["scenario_id"] = scenario_id
        if robot is not None:
            self.request["robot"] = robot
            max_speed = robot.get("max_speed", max_speed)
            max_turn_rate = robot.get("max_turn_rate", max_turn_rate)
        if sensing_range is not None:
            self.request["sensing_range"] = sensing_range
        self.api_key = api_key
        self.reward_fn = reward_fn
        self.max_speed = float(max_speed)
        self.max_turn_rate = float(max_turn_rate)
        # The clip is known once a session is open; until then the P3-DX's 5 m.
        self.sensing_range = float(sensing_range if sensing_range is not None
                                   else (robot or {}).get("max_range", 5.0))
        r, s, w = self.sensing_range, self.max_speed, self.max_turn_rate
        self.observation_space = gym.spaces.Box(
            low=np.array([0.0] * 8 + [0.0, -math.pi, -s, -w], dtype=np.float32),
            high=np.array([r] * 8 + [GOAL_DISTANCE_MAX, math.pi, s, w], dtype=np.float32),
            dtype=np.float32,
        )
        self.action_space = gym.spaces.Box(
            low=np.array([-s, -w], dtype=np.float32),
            high=np.array([s, w], dtype=np.float32),
            dtype=np.float32,
        )
        self.session: Session | None = None
        self._last: dict | None = None

    def _vector(self, o: dict) -> np.ndarray:
        r = self.sensing_range
        ranges = [r if x is None else min(max(x, 0.0), r) for x in o["ranges"]]
        pose, goal = o["pose"], o["goal"]
        bearing = math.atan2(goal["y"] - pose["y"], goal["x"] - pose["x"]) - pose["theta"]
        bearing = math.atan2(math.sin(bearing), math.cos(bearing))
        v = min(max(o["v"], -self.max_speed), self.max_speed)
        w = min(max(o["omega"], -self.max_turn_rate), self.max_turn_rate)
        return np.array(ranges + [o["goal_distance"], bearing, v, w], dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.close()
        noise_seed = seed if seed is not None else int(self.np_random.integers(0, 2**62))
        request = dict(self.request, seed=noise_seed)
        if options:
            request.update(options)
        self.session = Session(self.url, request, self.api_key)
        self.sensing_range = float(self.session.view.get("sensing_range", self.sensing_range))
        self._last = self.session.observation
        return self._vector(self._last), self._info(None)

    def _info(self, outcome: str | None) -> dict:
        # Deterministic for a seed and actions (check_env compares infos):
        # the session's id is `env.session.id`; the stored episode's id is
        # added on the step that ended it.
        info = {"observation": self._last, "outcome": outcome}
        if outcome is not None and self.session is not None:
            info["episode_id"] = self.session.episode_id
        return info

    def step(self, action):
        if self.session is None or not self.session.open:
            raise RuntimeError("call reset() first: the episode has ended")
        a = np.clip(np.asarray(action, dtype=np.float64), self.action_space.low,
                    self.action_space.high)
        previous = self._last
        answer = self.session.step(float(a[0]), float(a[1]))
        self._last = answer["observation"]
        outcome = self._last.get("outcome")
        reward = float(self.reward_fn(previous, a, self._last, outcome))
        terminated = bool(outcome is not None and OUTCOMES[outcome])
        truncated = bool(outcome is not None and not OUTCOMES[outcome])
        return self._vector(self._last), reward, terminated, truncated, self._info(outcome)

    def close(self):
        if self.session is not None:
            self.session.close()
            self.session = None
