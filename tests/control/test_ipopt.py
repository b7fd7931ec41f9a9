"""Ipopt (CasADi) on the MPC's NLP: optimality, constraints, warm starts (the callback route,
jaxwheel.control.ipopt), and the cross-check of the gradient solver against native Ipopt
(jaxwheel.control.ipopt_crosscheck, experiments/crosscheck_ipopt.py)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxwheel.control.config import ControllerConfig
from jaxwheel.control.controller import SlerpMPCController
from jaxwheel.control.ipopt import IpoptSettings, evaluate_cost, max_violation, solve_ipopt
from jaxwheel.control.ipopt_crosscheck import crosscheck_scenario, make_peers
from jaxwheel.control.mpc import project
from jaxwheel.control.problems import ProblemConfig, advance, random_scenario, scenario_problem
from jaxwheel.errors import ConfigError

N_PROBLEMS = 4
SEED = 11
OPTIONS = IpoptSettings(max_iter=150)
# The cross-check asserts with the controller's default refinement (L-BFGS, 40 iterations; measured:
# 98 % of 53 solved cold problems within 1 % of native Ipopt, docs/ipopt.md). Nothing is overridden.
SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


@pytest.fixture(scope="module")
def setup(robot):
    cfg = ControllerConfig()
    scenarios = [random_scenario(np.random.default_rng([SEED, i]), ProblemConfig(), robot)
                 for i in range(N_PROBLEMS)]
    problems = [scenario_problem(SlerpMPCController(cfg, robot), sc) for sc in scenarios]
    settings = SlerpMPCController(cfg, robot).settings
    return cfg, settings, scenarios, problems


@pytest.fixture(scope="module")
def crosscheck_rows(setup, robot):
    """The cross-check's cold rows (one cycle per scenario) against native Ipopt."""
    cfg, settings, scenarios, _ = setup
    peers = make_peers(settings, OPTIONS, fatrop=False)
    key = jax.random.PRNGKey(0)
    rows = []
    for i, sc in enumerate(scenarios):
        rows += crosscheck_scenario(sc, lambda s: scenario_problem(SlerpMPCController(cfg, robot), s),
                                    settings, peers, jax.random.fold_in(key, i), cycles=1,
                                    repeats=1, dt=cfg.dt, index=i)
    return rows


def _feasible_neighbours(rng, u, u_prev, settings, step, count):
    """Random feasible points near u: a Gaussian perturbation projected back onto the bounds and
    acceleration limits (mpc.project: clip the increments, then the values)."""
    out = []
    for _ in range(count):
        moved = np.asarray(project(jnp.asarray(u + rng.normal(size=u.shape) * step),
                                   jnp.asarray(u_prev), settings), dtype=float)
        out.append(moved)
    return out


def test_ipopt_solution_is_feasible_and_no_feasible_perturbation_improves_it(setup):
    _, settings, _, problems = setup
    problem = problems[1]
    res = solve_ipopt(problem, None, settings, options=OPTIONS)
    assert res.status in SUCCESS
    assert max_violation(res.controls, problem.u_prev, settings) <= 1e-7
    # Independent optimality check: evaluate the float64 cost at random feasible perturbations.
    rng = np.random.default_rng(0)
    inner = np.clip(res.controls, [settings.v_min + 1e-3, settings.w_min + 1e-3],
                    [settings.v_max - 1e-3, settings.w_max - 1e-3])
    base = evaluate_cost(res.controls, problem, None, settings)
    assert abs(evaluate_cost(inner, problem, None, settings) - base) < 0.05 * abs(base)
    for near in _feasible_neighbours(rng, res.controls, problem.u_prev, settings, 2e-3, 20):
        assert max_violation(near, problem.u_prev, settings) <= 1e-6
        assert evaluate_cost(near, problem, None, settings) >= base - 1e-6 * abs(base)


def test_exact_hessian_and_lbfgs_reach_the_same_optimum(setup):
    _, settings, _, problems = setup
    problem = problems[2]
    exact = solve_ipopt(problem, None, settings, options=OPTIONS)
    lbfgs = solve_ipopt(problem, None, settings,
                        options=IpoptSettings(hessian="limited-memory", max_iter=400))
    assert exact.status in SUCCESS and lbfgs.status in SUCCESS
    assert lbfgs.cost == pytest.approx(exact.cost, rel=1e-3)


def test_warm_start_from_the_previous_cycle_matches_a_cold_solve(setup):
    _, settings, scenarios, problems = setup
    first = solve_ipopt(problems[1], None, settings, options=OPTIONS)
    cfg = ControllerConfig()
    robot_next = advance(scenarios[1], first.controls[0], cfg.dt)
    from jaxwheel.robot import WheelchairParams

    problem = scenario_problem(SlerpMPCController(cfg, WheelchairParams()), robot_next)
    warm = solve_ipopt(problem, None, settings, warm=first, options=OPTIONS)
    cold = solve_ipopt(problem, None, settings, options=OPTIONS)
    assert warm.status in SUCCESS and cold.status in SUCCESS
    assert warm.cost == pytest.approx(cold.cost, rel=1e-4)
    assert max_violation(warm.controls, problem.u_prev, settings) <= 1e-7
    # The same previous command enters the acceleration limits: the first step is rate limited.
    assert np.all(np.abs(warm.controls[0] - np.asarray(problem.u_prev))
                  <= np.array([settings.dv_max, settings.dw_max]) + 1e-7)


def test_jax_solution_satisfies_bounds_and_acceleration_limits(crosscheck_rows):
    for row in crosscheck_rows:
        assert row["jax_max_violation"] <= 1e-6
        assert row["ipopt"]["max_violation"] <= 1e-6


def test_jax_cost_within_one_percent_of_ipopt_on_most_solved_problems(crosscheck_rows):
    solved = [r for r in crosscheck_rows if r["ipopt"]["success"]]
    passed = [r["jax_cost"] <= 1.01 * r["ipopt"]["cost"] + 1e-9 for r in solved]
    gaps = [round(r["ipopt"]["rel_gap"], 4) for r in crosscheck_rows]
    assert len(solved) >= N_PROBLEMS - 1 and sum(passed) >= len(solved) - 1, f"gaps {gaps}"


def test_ipopt_settings_are_validated():
    with pytest.raises(ConfigError, match="hessian"):
        IpoptSettings(hessian="bfgs")
    with pytest.raises(ConfigError, match="tol"):
        IpoptSettings(tol=0.0)


def test_app_writes_crosscheck_json(repo_dir, tmp_path):
    env = dict(os.environ, JAXWHEEL_THREADS="1")
    cmd = [sys.executable, str(repo_dir / "experiments" / "crosscheck_ipopt.py"), "n_problems=1",
           "cycles=2", "seed=5", "repeats=1", "ipopt.max_iter=60", f"hydra.run.dir={tmp_path}"]
    proc = subprocess.run(cmd, cwd=repo_dir, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads((tmp_path / "crosscheck.json").read_text())
    assert [(r["cycle"], r["kind"]) for r in out["problems"]] == [(0, "cold"), (1, "warm")]
    for row in out["problems"]:
        for key in ("jax_cost", "jax_ms", "jax_max_violation"):
            assert isinstance(row[key], float) and np.isfinite(row[key])
        for peer in ("ipopt", "from_jax"):
            assert isinstance(row[peer]["status"], str)
            for key in ("cost", "solve_ms", "eval_ms", "ipopt_ms", "wall_ms"):
                assert np.isfinite(row[peer][key])
            assert row[peer]["rel_gap"] == pytest.approx(
                (row["jax_cost"] - row[peer]["cost"]) / abs(row[peer]["cost"]))
    summary = out["summary"]
    assert summary["backend"] == "native"
    for kind in ("cold", "warm"):
        ipopt = summary[kind]["ipopt"]
        solved = [r for r in out["problems"] if r["kind"] == kind and r["ipopt"]["success"]]
        assert ipopt["n_solved"] == len(solved)
        if solved:  # the pass rate counts the solved problems only
            assert ipopt["pass_rate"] == np.mean(
                [r["jax_cost"] <= 1.01 * r["ipopt"]["cost"] + 1e-9 for r in solved])
    assert len(out["provenance"]["config_hash"]) == 16 and out["provenance"]["git_commit"]
    bad = subprocess.run(cmd[:2] + ["ipopt.backend=xyz", f"hydra.run.dir={tmp_path}"],
                         cwd=repo_dir, env=env, capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "ipopt.backend" in bad.stderr and "xyz" in bad.stderr
    bad = subprocess.run(cmd[:2] + ["n_problems=0", f"hydra.run.dir={tmp_path}"], cwd=repo_dir,
                         env=env, capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "n_problems" in bad.stderr
