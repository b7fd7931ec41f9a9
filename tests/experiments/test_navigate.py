"""experiments/navigate.py: one end-to-end run as a subprocess, bad inputs in-process."""

import json
import subprocess
import sys

import pytest
from _sim_apps import FAST, REPO, compose_app, load_app, small_world

from jaxwheel.config import run_app
from jaxwheel.errors import ConfigError

SUMMARY_KEYS = {
    "name", "seed", "controller", "outcome", "sim_time_s", "wall_time_s", "path_length_m",
    "min_clearance_m", "final_pose", "goal_position_error_m", "goal_heading_error_rad",
    "control_steps", "solve_ms", "message",
}


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    return small_world(tmp_path_factory.mktemp("world"))


def test_end_to_end_run_writes_every_output(world, tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, str(REPO / "experiments" / "navigate.py"), f"map.path={world}",
         "start=[0.8,1.5,0.0]", "goal=[3.8,1.5,0.0]", "seed=3", "name=room", *FAST,
         f"hydra.run.dir={out}"],
        capture_output=True, text=True, timeout=600, cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("room ")]
    assert len(lines) == 1 and "reached" in lines[0], proc.stdout[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    assert SUMMARY_KEYS <= set(summary)
    assert summary["outcome"] == "reached" and summary["seed"] == 3
    assert summary["controller"] == "slerp_mpc"
    assert summary["goal_position_error_m"] <= 0.10 and summary["goal_heading_error_rad"] <= 0.10
    assert summary["min_clearance_m"] > 0 and summary["control_steps"] > 0
    assert set(summary["solve_ms"]) == {"median", "p99", "max"}
    # The stage times account for the loop's wall time after the first step.
    stages = summary["stage_ms"]
    assert set(stages) == {"scan", "mapping", "sdf", "planning", "controller", "physics", "other"}
    assert min(stages.values()) >= 0 and stages["controller"] > 0 and stages["scan"] > 0
    steady_ms = 1e3 * (summary["wall_time_s"] - summary["first_step_wall_s"])
    assert sum(stages.values()) * (summary["control_steps"] - 1) <= 1.01 * steady_ms
    # What happened on the way: at least the goal, in time order, within the episode.
    events = summary["events"]
    assert any(e["event"] == "goal 0 reached" for e in events), events
    times = [e["t_s"] for e in events]
    assert times == sorted(times) and all(e["t_s"] <= e["until_s"] <= summary["sim_time_s"]
                                          for e in events)
    # The path the chair drove is at least the straight-line distance.
    assert summary["path_length_m"] >= 3.0 - 0.1
    csv = (out / "trajectory.csv").read_text().splitlines()
    assert len(csv) == summary["control_steps"] + 2  # header + steps + final state
    assert list(out.glob("*.png")), "no figures written"
    assert list(out.glob("rosbag*/*.mcap")), "no rosbag2 MCAP log written"


def _run_bad(capsys, overrides):
    navigate = load_app("navigate")
    cfg = compose_app("navigate", overrides)
    with pytest.raises(SystemExit) as exc:
        run_app(navigate.run)(cfg)
    assert exc.value.code != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: "), err
    return err[0]


def test_missing_map(capsys, tmp_path):
    line = _run_bad(capsys, [f"map.path={tmp_path}/nope.yaml", "start=[0,0,0]", "goal=[1,0,0]"])
    assert "nope.yaml" in line


def test_unparsable_map(capsys, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("image: [unclosed\n")
    line = _run_bad(capsys, [f"map.path={bad}", "start=[0,0,0]", "goal=[1,0,0]"])
    assert "bad.yaml" in line


@pytest.mark.parametrize("overrides, needle", [
    (["start=[0.1,1.5,0.0]", "goal=[3.0,1.5,0.0]"], "start"),  # rear overhang in the wall
    (["start=[1.0,1.5,0.0]", "goal=[30.0,1.5,0.0]"], "off the map"),
    (["start=[nan,1.5,0.0]", "goal=[3.0,1.5,0.0]"], "start: must be finite, got [nan, 1.5, 0.0]"),
    (["start=[1.0,1.5,0.0]", "goal=[3.0,1.5,0.0]", "controller.name=nonexistent"], "nonexistent"),
])
def test_bad_inputs_exit_with_one_line(capsys, world, overrides, needle):
    line = _run_bad(capsys, [f"map.path={world}", *overrides])
    assert needle in line


def test_cli_exit_code_and_single_stderr_line(tmp_path):
    proc = subprocess.run(
        [sys.executable, str(REPO / "experiments" / "navigate.py"),
         f"map.path={tmp_path}/missing.yaml", f"hydra.run.dir={tmp_path}/out"],
        capture_output=True, text=True, timeout=300, cwd=tmp_path,
    )
    assert proc.returncode == 2
    err = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(err) == 1 and "missing.yaml" in err[0], proc.stderr


def test_a_run_on_another_map_is_named_after_it(tmp_path):
    navigate = load_app("navigate")
    over = [f"map.path={tmp_path}/turtlebot3_world.yaml", "start=[0,0,0]", "goal=[1,0,0]"]
    cfg = compose_app("navigate", over)
    navigate.name_after_map(cfg, over)
    assert cfg.name == "turtlebot3_world"  # not the default scenario's "paper_corridor"
    for extra in (["name=mine"], ["scenario=lab_loop"]):
        cfg = compose_app("navigate", over + extra)
        before = cfg.name
        navigate.name_after_map(cfg, over + extra)
        assert cfg.name == before


def test_one_suite_episode_under_the_suites_rules(tmp_path, capsys):
    small_world(tmp_path)
    suite = tmp_path / "suite.json"
    suite.write_text(json.dumps([
        {"name": "far", "map": "room.yaml", "start": [0.8, 1.5, 0.0], "goal": [3.8, 1.5, 0.0]},
        {"name": "room_short", "map": "room.yaml", "start": [0.8, 1.5, 0.0],
         "goal": [3.8, 1.5, 0.0], "time_limit_s": 1}]))
    navigate = load_app("navigate")
    over = [f"suite={suite}", "controller=rpp", "seed=2", "log.bag=false", "viz.figures=false"]
    out = tmp_path / "out"
    summary = navigate.run(compose_app("navigate", [*over, "only=room_short"]), str(out))
    # The suite's 1 s limit ended it (sim.time_limit_s is 120 s), with the seed given.
    assert (summary["name"], summary["seed"], summary["outcome"]) == ("room_short", 2, "timeout")
    assert summary["sim_time_s"] == pytest.approx(1.0, abs=0.11)
    assert json.loads((out / "summary.json").read_text())["name"] == "room_short"
    with pytest.raises(ConfigError, match="already holds another run's results"):
        navigate.run(compose_app("navigate", [*over, "only=room_short"]), str(out))
    line = _run_bad(capsys, [*over, "only=room_shrt"])
    assert "did you mean room_short" in line
    assert "only: give one episode" in _run_bad(capsys, [*over, "only=[far,room_short]"])


@pytest.mark.parametrize("overrides, expected", [
    (["controller.safety.min_margin=0.02"], 0.02),  # the passability verdict follows the MPC's
    (["controller=dwa"], 0.03),  # a controller without one: the planner's own default
])
def test_planner_min_margin_is_the_controllers(overrides, expected):
    from jaxwheel.config import to_object

    cfg = compose_app("navigate", overrides)
    assert to_object(cfg.planner, "planner").passages.min_margin_m == expected
