"""experiments/paper_tables.py: the paper's table layout on synthetic outcomes, the seeded start
perturbation, and one tiny real run (2 trials, short MPC, a small room) end to end."""

import json

import numpy as np
import pytest
from _sim_apps import FAST, compose_app, load_app, small_world
from omegaconf import OmegaConf

from jaxwheel.maps.io import load_map
from jaxwheel.robot.params import WheelchairParams
from jaxwheel.sim.worlds import footprint_clearance

paper_tables = load_app("paper_tables")


def _trial(k, outcome, message="", rotation=0.0):
    summary = {"outcome": outcome, "message": message, "sim_time_s": 30.0 + k}
    return paper_tables.Trial(k, k - 1, np.zeros(3), summary, rotation)


@pytest.mark.parametrize("outcome, message, result, remark", [
    ("reached", "", "Success", "Reaching the target"),
    ("safe_stop", "no progress", "Fail", "Pausing at the safe area"),
    ("collision", "footprint touched an occupied cell", "Fail", "Hitting the wall"),
    ("collision", "hit a person", "Fail", "Hitting a person"),
    ("timeout", "time limit", "Fail", "Time limit reached"),
    ("error", "start: off the map", "Fail", "Error: start: off the map"),
])
def test_result_and_remark(outcome, message, result, remark):
    assert paper_tables.result_and_remark({"outcome": outcome, "message": message}) == (
        result, remark)


def test_table_layout_matches_the_paper():
    # The paper's Table 1 (TEB): Fail, Fail, Success, Success *, Success, Fail, Fail, Success.
    outcomes = ["collision", "collision", "reached", "reached", "reached", "collision",
                "collision", "reached"]
    trials = [_trial(k, o, rotation=3.0 if k == 4 else 0.2) for k, o in enumerate(outcomes, 1)]
    text = paper_tables.format_trial_table("teb", "paper_corridor", trials, 1.57)
    lines = text.splitlines()
    assert lines[2:4] == ["| Test | Result | Remark |", "|---|---|---|"]
    assert lines[4] == "| Test 1 | Fail | Hitting the wall |"
    assert lines[7] == "| Test 4 | Success | Reaching the target * |"
    assert lines[11] == "| Test 8 | Success | Reaching the target |"
    assert "Success rate: 4/8: 0.50 [0.22, 0.78] n=8" in text  # Wilson interval of 4/8
    assert paper_tables.ROTATION_FOOTNOTE in text


def test_solve_times_table_pools_trials_and_ipopt_solves():
    def trial(k, step, ipopt=None):
        t = _trial(k, "reached")
        t.summary["step_ms"] = dict(zip(("p50", "p90", "p99", "max"), step, strict=True))
        if ipopt:
            t.summary["ipopt"] = ipopt
        return t

    def ipopt(failed, late, cpu_max):
        times = {"p50": 10.0, "p90": 20.0, "p99": 30.0, "max": cpu_max}
        return {"solves": 100, "failed": failed, "late": late, "warm": 99, "cpu_ms": times,
                "wall_ms": times, "iterations": {"p50": 4, "p90": 6, "p99": 9, "max": 12},
                "statuses": {"Solve_Succeeded": 100 - failed, "Maximum_Iterations_Exceeded":
                             failed - late}}

    results = {"slerp_mpc": [trial(1, (3, 4, 5, 6)), trial(2, (5, 6, 9, 20))],
               "ipopt_mpc": [trial(1, (12, 20, 35, 40), ipopt(3, 1, 40.0)),
                             trial(2, (14, 22, 33, 90), ipopt(2, 2, 80.0))]}
    rows = {ln.split("|")[1].strip(): [c.strip() for c in ln.split("|")[1:-1]]
            for ln in paper_tables.format_solve_times(results).splitlines()[2:4]}
    assert rows["slerp_mpc"][1:3] == ["4.0 / 5.0 / 9.0 / 20.0", "-"]
    assert rows["ipopt_mpc"][1:5] == ["13.0 / 21.0 / 35.0 / 90.0", "200", "5 (3)",
                                      "10.0 / 20.0 / 30.0 / 80.0"]
    assert rows["ipopt_mpc"][7] == "Maximum_Iterations_Exceeded 2, Solve_Succeeded 195"


def test_summary_counts_failure_modes():
    results = {
        "slerp_mpc": [_trial(1, "reached"), _trial(2, "safe_stop"), _trial(3, "reached")],
        "dwa": [_trial(1, "collision"), _trial(2, "timeout"), _trial(3, "collision")],
    }
    rows = {ln.split("|")[1].strip(): [c.strip() for c in ln.split("|")[1:-1]]
            for ln in paper_tables.format_summary(results).splitlines()[2:]}
    assert rows["slerp_mpc"][1:6] == ["2/3: 0.67 [0.21, 0.94] n=3", "0", "1", "0", "0"]
    assert rows["slerp_mpc"][6].startswith(f"{np.mean([31.0, 33.0]):.1f} [")
    assert rows["slerp_mpc"][6].endswith(" n=2")
    assert rows["slerp_mpc"][7].startswith("5/8: 0.62 [0.31, 0.86] n=8")  # the paper's, too
    assert rows["dwa"][1:7] == ["0/3: 0.00 [0.00, 0.56] n=3", "2", "0", "1", "0", "- n=0"]


def test_paired_table_against_the_first_controller():
    results = {
        "slerp_mpc": [_trial(k, "reached") for k in range(1, 9)],
        "teb": [_trial(k, "reached" if k <= 2 else "collision") for k in range(1, 9)],
    }
    text = paper_tables.format_paired(results)
    row = next(ln for ln in text.splitlines() if ln.startswith("| teb"))
    # 6 discordant pairs all favouring slerp_mpc: exact McNemar p = 2 / 2**6.
    assert row.startswith(f"| teb | 8 | 6 | 0 | {2 / 2 ** 6:.3g} | 2 | +0.0 | 1 |")
    assert paper_tables.format_paired({"teb": results["teb"]}) == ""


def test_total_rotation_wraps_angles():
    theta = np.array([3.0, -3.0, -2.9])  # +0.283 across the +-pi seam, then +0.1
    assert paper_tables.total_rotation(theta) == pytest.approx(2 * np.pi - 6.0 + 0.1)


def test_perturbed_start_is_seeded_and_clear(repo_dir):
    grid = load_map(repo_dir / "configs" / "worlds" / "paper_corridor.yaml")
    robot = WheelchairParams()
    start = np.array([-2.0, -0.5, 0.0])
    a = paper_tables.perturbed_start(start, 3, 0.1, 0.1, grid, robot, 0.1)
    b = paper_tables.perturbed_start(start, 3, 0.1, 0.1, grid, robot, 0.1)
    c = paper_tables.perturbed_start(start, 4, 0.1, 0.1, grid, robot, 0.1)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    for pose in (a, c):
        assert footprint_clearance(grid, pose, robot) >= 0.1
        assert np.hypot(*(pose[:2] - start[:2])) < 0.6


def test_impossible_start_noise_is_a_config_error(repo_dir):
    grid = load_map(repo_dir / "configs" / "worlds" / "paper_corridor.yaml")
    with pytest.raises(paper_tables.ConfigError, match="initial_pose_noise"):
        paper_tables.perturbed_start(np.array([-2.0, -0.5, 0.0]), 0, 0.1, 0.1, grid,
                                     WheelchairParams(), 5.0, attempts=5)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """2 trials x 2 controllers (short MPC, rpp) in a 6 x 3 m room: the real loop end to end,
    on FAST's planar scan and true pose (the tables do not depend on the sensing)."""
    tmp = tmp_path_factory.mktemp("paper")
    world = small_world(tmp)
    mpc = [f"+controller_overrides.slerp_mpc.{o.removeprefix('controller.')}"
           for o in FAST if o.startswith("controller.")]
    cfg = compose_app("paper_tables", [
        f"map.path={world}", "name=room", "start=[0.8,1.5,0.0]", "goal=[3.0,1.5,0.0]",
        "sim.time_limit_s=30", "sim.lidar.model=planar", "sim.localization=true", "trials=2", "controllers=[slerp_mpc,rpp]",
        *mpc, "figures.case2_test=2",
        "progress=false"])
    out = tmp / "out"
    result = paper_tables.run(cfg, str(out))
    return out, result, cfg


def test_tiny_real_run_writes_tables_results_and_figures(tiny_run):
    out, result, cfg = tiny_run
    assert set(result) == {"slerp_mpc", "rpp"}
    assert all(r["trials"] == 2 for r in result.values())
    doc = (out / "tables.md").read_text()
    assert "### slerp_mpc on room" in doc and "### rpp on room" in doc
    for name in result:
        episodes = json.loads((out / name / "results.json").read_text())["episodes"]
        assert [ep["seed"] for ep in episodes] == [0, 1]
        # Same seed -> same perturbed start for every controller.
        assert episodes[1]["start"] == json.loads(
            (out / "slerp_mpc" / "results.json").read_text())["episodes"][1]["start"]
        for ep in episodes:
            assert doc.count(f"| {ep['result']} | {ep['remark']}") >= 1
    # The short MPC drives 2.2 m across an empty room.
    assert result["slerp_mpc"]["outcomes"] == ["reached", "reached"]
    for fig in ("fig10_test1_panels.png", "fig11_test2_trajectories.png",
                "fig12_test2_panels.png"):
        assert (out / fig).read_bytes()[:4] == b"\x89PNG"
    assert OmegaConf.select(cfg, "controllers") == ["slerp_mpc", "rpp"]


def test_results_feed_aggregate(tiny_run, tmp_path):
    out, result, _ = tiny_run
    aggregate = load_app("aggregate")
    agg = aggregate.aggregate_dir(out, tmp_path / "agg", plots=False)
    labels = {g["label"]: g for g in agg["groups"]}
    assert set(labels) == {"controller=slerp_mpc", "controller=rpp"}
    for name, r in result.items():
        g = labels[f"controller={name}"]
        assert g["metrics"]["success"]["mean"] == pytest.approx(
            r["outcomes"].count("reached") / 2)


@pytest.mark.parametrize("overrides, needle", [
    (["trials=2"], "figures.case2_test"),  # the default Fig. 11 test 4 does not exist
    (["controllers=[]"], "controllers"),
    (["controllers=[teb,teb]"], "controllers"),
    (["+controller_overrides.dwa.max_vel_x=1.0"], "controller_overrides"),
])
def test_bad_settings_fail_before_running(capsys, tmp_path, overrides, needle):
    from jaxwheel.config import run_app

    cfg = compose_app("paper_tables", overrides)
    with pytest.raises(SystemExit) as exc:
        run_app(lambda c: paper_tables.run(c, str(tmp_path)))(cfg)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err


def test_trials_are_recorded_and_a_resumed_run_runs_only_the_missing_ones(tiny_run, tmp_path):
    import shutil

    out, result, cfg = tiny_run
    lines = (out / "episodes.jsonl").read_text().splitlines()
    assert sorted(json.loads(x)["entry"] for x in lines) == [
        "rpp/test1", "rpp/test2", "slerp_mpc/test1", "slerp_mpc/test2"]
    with pytest.raises(paper_tables.ConfigError, match="resume=true"):
        paper_tables.run(cfg, str(out))
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    more = cfg.copy()
    more.trials, more.resume = 3, True
    again = paper_tables.run(more, str(copy))
    now = (copy / "episodes.jsonl").read_text().splitlines()
    assert now[:4] == lines and len(now) == 6  # one new trial per controller, nothing re-run
    for name, r in result.items():
        assert again[name]["outcomes"][:2] == r["outcomes"] and again[name]["trials"] == 3
    # The figures of a resumed run are drawn from the recorded trajectories.
    assert (copy / "fig11_test2_trajectories.png").stat().st_mtime > (
        out / "fig11_test2_trajectories.png").stat().st_mtime
