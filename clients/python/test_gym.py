"""CI test of the Gymnasium package against a real server (test_gym.sh).

    CULDESAC_URL=http://127.0.0.1:PORT python test_gym.py
"""

from __future__ import annotations

import json
import os
import sys
import urllib.request

import numpy as np
from gymnasium.utils.env_checker import check_env

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "examples"))
from culdesac_gym import CuldesacEnv, SessionError  # noqa: E402
import wall_follower  # noqa: E402

URL = os.environ["CULDESAC_URL"]


def get(path: str) -> dict:
    with urllib.request.urlopen(URL + path, timeout=60) as r:
        return json.loads(r.read())


def main() -> None:
    # Gymnasium's own checker: spaces, reset/step signatures, seeding determinism.
    env = CuldesacEnv(url=URL, scenario_id="u", max_steps=200, name="check-env")
    check_env(env, skip_render_check=True)
    env.close()
    print("check_env passed")

    # Same seed, same actions: the same observations.
    env = CuldesacEnv(url=URL, scenario_id="snail", max_steps=50)
    runs = []
    for _ in range(2):
        obs, _ = env.reset(seed=4)
        seen = [obs]
        for i in range(30):
            obs, *_ = env.step(np.array([0.4, 0.2 * np.sin(i)], dtype=np.float32))
            seen.append(obs)
        runs.append(np.stack(seen))
    env.close()
    assert np.array_equal(runs[0], runs[1]), "same seed and actions, same observations"
    print("determinism passed")

    # A replaceable reward.
    env = CuldesacEnv(url=URL, scenario_id="u", max_steps=20,
                      reward_fn=lambda prev, a, o, outcome: -o["step"])
    env.reset(seed=0)
    _, reward, *_ = env.step(env.action_space.sample())
    assert reward == -1, reward
    env.close()

    # The example drives an episode to an outcome, stored on the server.
    result = wall_follower.run(URL, "u", seed=1, max_steps=3000)
    assert result["outcome"] == "reached_goal", result  # deterministic: seed 1 in the U
    episode = get(f"/v1/episodes/{result['episode_id']}")
    assert episode["status"] == "completed", episode
    # What the session was opened with: its name, and the default sensing
    # range (the robot's sonar range, 5 m for the P3-DX).
    assert episode["controller"] == {"kind": "external", "name": "wall-follower",
                                     "params": {"name": "wall-follower", "sensing_range": 5.0}}, \
        episode["controller"]
    assert episode["outcome"] == result["outcome"]
    print(f"wall follower: {result['outcome']} in {result['steps']} steps "
          f"(episode {result['episode_id']})")

    # A problem on the socket is raised as SessionError, pointer and all.
    env = CuldesacEnv(url=URL, scenario_id="u", max_steps=20)
    env.reset(seed=0)
    try:
        env.session._ask({"v": "fast", "omega": 0})
        raise AssertionError("a bad command must be refused")
    except SessionError as e:
        assert e.problem["errors"][0]["pointer"] == "/v", e.problem
    env.close()
    print("gymnasium package passed")


if __name__ == "__main__":
    main()
