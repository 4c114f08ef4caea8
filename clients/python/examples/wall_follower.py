"""A simple wall follower driving culdesac through the Gymnasium environment.

    python examples/wall_follower.py [URL] [SCENARIO_ID]

Heads for the goal while the way ahead is free; with an obstacle ahead it
turns left and keeps the obstacle on its right at about 0.6 m (a right-hand
wall follower on sonars S5–S7), and leaves the wall again when the goal's
bearing is clear. Prints the outcome and the stored episode.
"""

from __future__ import annotations

import sys

import numpy as np

from culdesac_gym import CuldesacEnv

KEEP = 0.6  # metres to keep from the wall on the right


def act(obs: np.ndarray, following: bool) -> tuple[np.ndarray, bool]:
    ranges, bearing = obs[:8], float(obs[9])
    front = float(min(ranges[2:6]))
    right = float(min(ranges[5], ranges[6], ranges[7]))
    if front < 0.9:
        # Something ahead: turn left in place until the way is free.
        return np.array([0.0, 0.8], dtype=np.float32), True
    if following:
        # Leave once the goal is ahead-ish and the way toward it is free.
        if abs(bearing) < 0.3 and front > 2.0:
            following = False
        else:
            omega = float(np.clip(1.5 * (KEEP - right), -0.8, 0.8))
            return np.array([0.3, omega], dtype=np.float32), True
    omega = float(np.clip(1.2 * bearing, -0.8, 0.8))
    return np.array([0.4, omega], dtype=np.float32), following


def run(url: str, scenario_id: str, seed: int = 1, max_steps: int = 3000) -> dict:
    env = CuldesacEnv(url=url, scenario_id=scenario_id, max_steps=max_steps, name="wall-follower")
    obs, info = env.reset(seed=seed)
    following, total, steps = False, 0.0, 0
    while True:
        action, following = act(obs, following)
        obs, reward, terminated, truncated, info = env.step(action)
        total += reward
        steps += 1
        if terminated or truncated:
            break
    env.close()
    return {"outcome": info["outcome"], "episode_id": info["episode_id"], "steps": steps,
            "return": total}


if __name__ == "__main__":
    url = sys.argv[1] if len(sys.argv) > 1 else "http://127.0.0.1:8080"
    scenario = sys.argv[2] if len(sys.argv) > 2 else "u"
    result = run(url, scenario)
    print(f"{result['outcome']} after {result['steps']} steps, return {result['return']:.1f}; "
          f"episode {url}/v1/episodes/{result['episode_id']}")
