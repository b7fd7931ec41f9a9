"""experiments/aggregate.py on a synthetic Hydra multirun directory written in tmp_path."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
import yaml
from _sim_apps import REPO, compose_app, load_app
from scipy import stats

aggregate = load_app("aggregate")

GAMMAS = ["0", "0.5", "2"]
SEEDS = [0, 1, 2]
SCENARIOS = ["a", "b", "c", "d"]


def _episode(rng, name, seed, gamma):
    """A plausible summary; success gets likelier with gamma so the table has a trend."""
    p = 0.3 + 0.3 * float(gamma)
    outcome = "reached" if rng.random() < min(p, 0.95) else rng.choice(
        ["collision", "safe_stop", "timeout"])
    return {
        "name": name, "seed": seed, "controller": "slerp_mpc", "outcome": str(outcome),
        "sim_time_s": float(rng.uniform(20, 40)), "wall_time_s": 1.0,
        "path_length_m": float(rng.uniform(7, 9)), "min_clearance_m": 0.2,
        "final_pose": [0.0, 0.0, 0.0], "goal_position_error_m": 0.05,
        "goal_heading_error_rad": float(rng.uniform(0, 0.1)), "control_steps": 300,
        "solve_ms": {"median": float(rng.uniform(10, 20)), "p99": 30.0, "max": 40.0},
        "message": "", "rms_jerk": float(rng.uniform(0.5, 2.0)),
    }


def _write_run(job_dir, overrides, episodes, suite=None):
    (job_dir / ".hydra").mkdir(parents=True)
    # As Hydra writes it: a YAML list of the job's override strings.
    (job_dir / ".hydra" / "overrides.yaml").write_text(yaml.safe_dump(overrides))
    config = {"seed": 0, "seeds": 1, "suite": suite or "suites/sweep6.json"}
    (job_dir / ".hydra" / "config.yaml").write_text(yaml.safe_dump(config))
    (job_dir / "results.json").write_text(json.dumps({"episodes": episodes, "aggregate": {}}))


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    """gamma x seed sweep: one Hydra job per (gamma, seed) as `-m gamma=... seed=...` makes."""
    root = tmp_path_factory.mktemp("multirun")
    rng = np.random.default_rng(7)
    truth = {}
    job = 0
    for gamma in GAMMAS:
        for seed in SEEDS:
            eps = [_episode(rng, s, seed, gamma) for s in SCENARIOS]
            truth[(gamma, seed)] = eps
            _write_run(root / str(job), ["+experiment=gamma_sweep",
                                          f"controller.weights.gamma={gamma}", f"seed={seed}"], eps)
            job += 1
    (root / "multirun.yaml").write_text("hydra: {}\n")
    return root, truth


def test_groups_by_swept_value_and_pools_seeds(sweep, tmp_path):
    root, truth = sweep
    result = aggregate.aggregate_dir(root, tmp_path / "out", ignore=["seed"], plots=False)
    assert result["varying"] == ["controller.weights.gamma"]
    groups = result["groups"]
    assert [g["overrides"]["controller.weights.gamma"] for g in groups] == GAMMAS
    for g in groups:
        assert g["seeds"] == SEEDS and g["episodes"] == len(SEEDS) * len(SCENARIOS)


def test_confidence_interval_matches_scipy(sweep, tmp_path):
    root, truth = sweep
    result = aggregate.aggregate_dir(root, tmp_path / "out", ignore=["seed"], plots=False)
    for g in result["groups"]:
        gamma = g["overrides"]["controller.weights.gamma"]
        # Independent reference: per-seed suite means, then scipy's t interval.
        per_seed = [np.mean([e["outcome"] == "reached" for e in truth[(gamma, s)]]) for s in SEEDS]
        m = g["metrics"]["success"]
        assert m["mean"] == pytest.approx(np.mean(per_seed))
        if np.std(per_seed) > 0:
            lo, hi = stats.t.interval(0.95, len(per_seed) - 1, loc=np.mean(per_seed),
                                      scale=stats.sem(per_seed))
            # Rates: the interval is clipped to [0, 1].
            assert (m["ci_low"], m["ci_high"]) == pytest.approx((max(lo, 0.0), min(hi, 1.0)))
        # Time to goal averages reached episodes only.
        per_seed_t = [np.mean([e["sim_time_s"] for e in truth[(gamma, s)]
                               if e["outcome"] == "reached"] or [np.nan]) for s in SEEDS]
        finite = [v for v in per_seed_t if math.isfinite(v)]
        assert g["metrics"]["time_to_goal_s"]["mean"] == pytest.approx(np.mean(finite))
        assert g["metrics"]["time_to_goal_s"]["n"] == len(finite)


def test_mean_ci_edge_cases():
    mean, lo, hi, n = aggregate.mean_ci([2.0])
    assert (mean, n) == (2.0, 1) and math.isnan(lo) and math.isnan(hi)
    assert aggregate.mean_ci([float("nan")])[3] == 0
    mean, lo, hi, n = aggregate.mean_ci([1.0, 1.0, 1.0])
    assert (mean, lo, hi, n) == (1.0, 1.0, 1.0, 3)


def test_rate_interval_is_clipped_to_0_1(tmp_path):
    # Two seeds, success 1/2 and 2/2: the t interval (1 dof: quantile 12.7) spans far past 1.
    eps = [{"name": n, "seed": 0, "outcome": o} for n, o in (("a", "reached"), ("b", "timeout"))]
    eps += [{"name": n, "seed": 1, "outcome": "reached"} for n in ("a", "b")]
    _write_run(tmp_path / "s" / "0", ["controller=x"], eps)
    result = aggregate.aggregate_dir(tmp_path / "s", plots=False)
    m = result["groups"][0]["metrics"]["success"]
    assert m["mean"] == 0.75 and m["ci_low"] == 0.0 and m["ci_high"] == 1.0
    assert "0.75 [0.00, 1.00]" in result["table"]


def test_seeds_inside_one_job_are_samples_too(tmp_path):
    """`evaluate seeds=3` puts all seeds in one results.json: they still form the interval."""
    rng = np.random.default_rng(1)
    eps = [_episode(rng, s, seed, "1") for seed in SEEDS for s in SCENARIOS]
    _write_run(tmp_path / "sweep" / "0", ["controller.weights.gamma=1", "seeds=3"], eps)
    result = aggregate.aggregate_dir(tmp_path / "sweep", plots=False)
    (g,) = result["groups"]
    assert g["seeds"] == SEEDS and g["metrics"]["success"]["n"] == 3


def test_writes_table_csv_json_and_figure(sweep, tmp_path):
    root, _ = sweep
    out = tmp_path / "out"
    result = aggregate.aggregate_dir(root, out, ignore=["seed"])
    table = (out / "aggregate.md").read_text().splitlines()
    assert table[0].startswith("| configuration | seeds | episodes | success rate")
    for heading in ("collision rate", "time to goal", "path length", "goal heading error",
                    "RMS jerk", "solve time"):
        assert heading in table[0]
    assert "BARN score" not in table[0]  # not a BARN suite
    assert sum(ln.startswith("| controller.weights.gamma=") for ln in table) == len(GAMMAS)
    assert "±" in "\n".join(table)
    rows = list((out / "aggregate.csv").read_text().splitlines())
    assert len(rows) == 1 + len(GAMMAS)
    assert json.loads((out / "aggregate.json").read_text())["varying"] == result["varying"]
    png = (out / "aggregate.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"


def test_barn_suite_gets_scores(tmp_path):
    suite = tmp_path / "barn.json"
    suite.write_text(json.dumps({"time_limit_s": 100, "episodes": [
        {"name": "w0", "map": "m.yaml", "start": [0, 0, 0], "goal": [10, 0, 0],
         "reference_path_m": 10.0}]}))
    eps = [{"name": "w0", "seed": s, "outcome": "reached", "sim_time_s": t}
           for s, t in ((0, 20.0), (1, 30.0), (2, 60.0))]
    eps.append({"name": "w0", "seed": 3, "outcome": "collision", "sim_time_s": 4.0})
    _write_run(tmp_path / "runs" / "0", ["controller=dwa"], eps, suite=str(suite))
    result = aggregate.aggregate_dir(tmp_path / "runs", plots=False)
    m = result["groups"][0]["metrics"]["barn_score"]
    # t_opt = 5 s: 20 s -> 5/20, 30 s -> 5/30, 60 s clipped to 40 s -> 5/40, collision -> 0.
    assert m["mean"] == pytest.approx(np.mean([0.25, 5 / 30, 0.125, 0.0]))
    barn_rows = [ln for ln in result["table"].splitlines() if ln.startswith("| controller=dwa | 4 |")]
    assert barn_rows and "| 0.750 | 0.250 | 0.000 |" in barn_rows[-1]
    assert "published move_base DWA" in result["table"] and "kinematic" in result["table"]


def test_no_runs_is_a_clear_error(tmp_path):
    with pytest.raises(aggregate.AggregateError, match="no results.json"):
        aggregate.aggregate_dir(tmp_path)


def test_cli_runs(sweep, tmp_path):
    root, _ = sweep
    proc = subprocess.run(
        [sys.executable, str(REPO / "experiments" / "aggregate.py"), f"dir={root}",
         f"out={tmp_path / 'cli'}", "plots=false", f"hydra.run.dir={tmp_path / 'h'}"],
        capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "controller.weights.gamma=0.5" in proc.stdout
    assert (tmp_path / "cli" / "aggregate.md").is_file()


def test_bad_dir_exits_with_one_line(capsys, tmp_path):
    from jaxwheel.config import run_app

    cfg = compose_app("aggregate", [f"dir={tmp_path / 'none'}"])
    with pytest.raises(SystemExit) as exc:
        run_app(aggregate.run)(cfg)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: dir:") and "none" in err[0]
