"""experiments/evaluate.py in-process on a tiny suite: one good episode, one error episode."""

import json

import pytest
from _sim_apps import FAST, compose_app, load_app, small_world


@pytest.fixture(scope="module")
def suite(tmp_path_factory):
    d = tmp_path_factory.mktemp("suite")
    small_world(d)
    path = d / "suite.json"
    path.write_text(json.dumps([
        {"name": "room", "map": "room.yaml", "start": [0.8, 1.5, 0.0], "goal": [3.8, 1.5, 0.0],
         "goal_tolerance": {"position_m": 0.3, "heading_rad": None}, "time_limit_s": 30},
        {"name": "missing_map", "map": "missing.yaml", "start": [0, 0, 0], "goal": [1, 0, 0]},
        {"name": "nan_goal", "map": "room.yaml", "start": [0.8, 1.5, 0.0],
         "goal": [float("nan"), 1.5, 0.0]},
    ]))
    return path


def test_tiny_suite_with_error_episodes(suite, tmp_path, capsys):
    evaluate = load_app("evaluate")
    cfg = compose_app("evaluate", [f"suite={suite}", "seeds=1", "progress=false", *FAST])
    results = evaluate.run(cfg, out_dir=str(tmp_path))
    written = json.loads((tmp_path / "results.json").read_text())
    assert written == json.loads(json.dumps(results))
    episodes = {e["name"]: e for e in written["episodes"]}
    assert set(episodes) == {"room", "missing_map", "nan_goal"}
    assert episodes["room"]["outcome"] == "reached"
    # The per-episode rule (0.3 m, any heading) ended the run before the 0.10 m default would.
    assert episodes["room"]["goal_position_error_m"] <= 0.3
    assert episodes["missing_map"]["outcome"] == "error"
    assert "missing.yaml" in episodes["missing_map"]["message"]
    assert episodes["nan_goal"]["outcome"] == "error" and "goal" in episodes["nan_goal"]["message"]
    agg = written["aggregate"]
    assert (agg["reached"], agg["error"], agg["collision"]) == (1, 2, 0)
    assert agg["success_rate"] == pytest.approx(1 / 3)
    table = capsys.readouterr().out
    assert "missing_map" in table and "success_rate" in table
