"""Runs the example client against a real culdesac server.

    CULDESAC_URL=http://127.0.0.1:8080 python3 examples/python/test_client.py

Prints 'N passed, N failed' and exits non-zero on any failure.
"""

import os
import sys
import traceback

sys.path.insert(0, os.path.dirname(__file__))
from culdesac_client import ApiError, Culdesac  # noqa: E402

client = Culdesac(os.environ.get("CULDESAC_URL", "http://127.0.0.1:8080"))


def test_the_server_is_healthy():
    assert client.health()


def test_an_episode_runs_and_its_trajectory_comes_back_three_ways():
    ep = client.run_episode(scenario_id="u", seed=1)
    assert ep["status"] == "completed", ep
    assert ep["outcome"] == "reached_goal", ep
    samples = client.trajectory(ep["id"])["samples"]
    assert len(samples) == ep["metrics"]["steps"] + 1
    assert client.trajectory_ndjson(ep["id"]) == samples
    streamed = list(client.stream_trajectory(ep["id"]))
    assert streamed == samples
    assert client.plot_svg(ep["id"]).startswith("<svg")


def test_a_live_stream_delivers_samples_then_the_outcome():
    ep = client.create_episode(scenario_id="snail", seed=2)
    stream = client.stream_trajectory(ep["id"])
    count = 0
    try:
        while True:
            next(stream)
            count += 1
    except StopIteration as end:
        final = end.value
    assert count > 100
    assert final["outcome"] == "reached_goal", final


def test_bad_input_is_a_problem_with_a_pointer():
    try:
        client.create_episode(scenario_id="snail", controller={"kind": "genetic_fuzzy", "params": {"fuzzy": {"speed_hihg": 1}}})
    except ApiError as e:
        assert e.status == 422, e
        assert e.problem["errors"][0]["pointer"] == "/controller/params/fuzzy/speed_hihg", e.problem
    else:
        raise AssertionError("a typo was accepted")


def test_a_tuning_job_reports_generations_and_yields_a_usable_controller():
    job = client.create_tuning_job(scenario_ids=["u"], population=4, generations=2, seed=3, max_steps=4000, episode_seeds=[1])
    events = list(client.tuning_events(job["id"]))
    kinds = [e for e, _ in events]
    assert kinds.count("generation") == 2, kinds
    assert kinds[-1] == "completed", kinds
    done = client.tuning_job(job["id"])
    assert done["status"] == "completed"
    controller = client.controller(done["controller_id"])
    assert controller["kind"] == "genetic_fuzzy"
    ep = client.run_episode(scenario_id="u", controller_id=controller["id"], seed=1)
    assert ep["status"] == "completed", ep


def main():
    tests = [(n, f) for n, f in globals().items() if n.startswith("test_") and callable(f)]
    passed = failed = 0
    for name, fn in tests:
        try:
            fn()
            passed += 1
            print(f"ok   {name}")
        except Exception:  # noqa: BLE001 - report every failure
            failed += 1
            print(f"FAIL {name}")
            traceback.print_exc()
    print(f"{passed} passed, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
