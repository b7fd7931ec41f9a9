"""The CasADi-native NLP (jaxwheel.control.ipopt_native): its objective equals the JAX
total_cost in float64 (the independent check of cost.py), its gradient equals jax.grad, and Ipopt
solves it (warm starts, bounds, bad input)."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxwheel.control.config import ControllerConfig, CostTermsConfig
from jaxwheel.control.controller import SlerpMPCController
from jaxwheel.control.cost import (
    EXTRA_TERMS,
    CostWeights,
    MovingObstacles,
    switched_weights,
    total_cost,
)
from jaxwheel.control.ipopt import IpoptSettings, casadi, evaluate_cost, max_violation
from jaxwheel.control.ipopt_native import SUCCESS, NativeNLP, check_grid, check_stage_hessian
from jaxwheel.control.problems import ProblemConfig, random_scenario, scenario_problem
from jaxwheel.errors import ConfigError, JaxwheelError

SEED = 21
N_PROBLEMS = 3
N_CONTROLS = 4
PAPER = CostTermsConfig(**dict.fromkeys(EXTRA_TERMS, False))


def _settings(robot, **cost):
    cfg = ControllerConfig()
    cfg = dataclasses.replace(cfg, cost=dataclasses.replace(cfg.cost, **cost)) if cost else cfg
    return SlerpMPCController(cfg, robot).settings, cfg


def _random_controls(rng, settings):
    return rng.uniform([settings.v_min, settings.w_min], [settings.v_max, settings.w_max],
                       size=(settings.horizon, 2))


def _with_people_and_weights(rng, problem, controls, settings):
    """The problem with people near the chair's predicted path (one masked out), random
    positive weights, random margins and a rotated SDF origin: every parameter exercised."""
    from jaxwheel.control.cost import predict_states

    states = np.asarray(predict_states(jnp.asarray(problem.x0), jnp.asarray(controls),
                                       settings.cost.dt))
    n1, k = settings.horizon + 1, np.shape(problem.moving.radii)[0]  # the slots are static
    drift = rng.normal(0.0, 0.02, size=(k, 1, 2)) * np.arange(n1)[None, :, None]
    centres = states[None, :, :2] + rng.normal(0.0, 0.4, size=(k, 1, 2)) + drift
    mask = (np.arange(k) % 3 != 1).astype(float)  # some slots empty
    moving = MovingObstacles(centres=centres, radii=rng.uniform(0.15, 0.35, k), mask=mask)
    weights = CostWeights(*rng.uniform(0.1, 3.0, len(CostWeights._fields)))
    field = problem.field._replace(origin=np.asarray(problem.field.origin, float)
                                   + np.array([0.05, -0.03, rng.uniform(-0.3, 0.3)]))
    margins = rng.uniform([0.03, 0.02], [0.12, 0.06])
    return problem._replace(moving=moving, weights=weights, field=field, margins=margins)


# Compiled once per (shapes, CostSettings) in float64: op by op, the 36 evaluations of the
# equality test took ~100 s of a loaded CI run.
_value_and_grad = jax.jit(jax.value_and_grad(total_cost), static_argnums=3)


def _jax_cost(controls, problem, settings):
    with jax.enable_x64(True):
        cast = lambda a: jnp.asarray(a, jnp.float64)  # noqa: E731
        p = jax.tree_util.tree_map(cast, problem)
        value, grad = _value_and_grad(cast(controls), p, p.weights, settings.cost)
        return float(value), np.asarray(grad)


VARIANTS = {
    "circles": {},  # the default: covering circles, speed-dependent margins
    "rectangle": {"footprint_model": "rectangle"},
}


@pytest.fixture(scope="module", params=list(VARIANTS))
def variant(request, robot):
    settings, cfg = _settings(robot, **VARIANTS[request.param])
    scenarios = [random_scenario(np.random.default_rng([SEED, i]), ProblemConfig(), robot)
                 for i in range(N_PROBLEMS)]
    problems = [scenario_problem(SlerpMPCController(cfg, robot), sc) for sc in scenarios]
    nlp = NativeNLP.for_problem(settings, IpoptSettings(), problems[0])
    return settings, problems, nlp


def test_native_objective_equals_total_cost_in_float64_people_included(variant):
    settings, problems, nlp = variant
    rng = np.random.default_rng(SEED)
    worst = 0.0
    for problem in problems:
        for _ in range(N_CONTROLS):
            u = _random_controls(rng, settings)
            full = _with_people_and_weights(rng, problem, u, settings)
            expected, _ = _jax_cost(u, full, settings)
            worst = max(worst, abs(nlp.cost(u, full) - expected) / abs(expected))
            plain, _ = _jax_cost(u, problem, settings)  # no people, the problem's own weights
            worst = max(worst, abs(nlp.cost(u, problem) - plain) / abs(plain))
            # controller/cost=paper: every extra term switched off (zero weights)
            paper = full._replace(weights=switched_weights(full.weights, PAPER))
            expected, _ = _jax_cost(u, paper, settings)
            worst = max(worst, abs(nlp.cost(u, paper) - expected) / abs(expected))
    assert worst <= 1e-9


def test_native_gradient_equals_jax_gradient(variant):
    settings, problems, nlp = variant
    rng = np.random.default_rng(SEED + 1)
    u = _random_controls(rng, settings)
    problem = _with_people_and_weights(rng, problems[0], u, settings)
    _, expected = _jax_cost(u, problem, settings)
    got = nlp.gradient(u, problem)
    assert np.allclose(got, expected, rtol=1e-7, atol=1e-9 * np.abs(expected).max())


def test_ipopt_solves_the_native_nlp_and_warm_starts(variant, robot):
    settings, problems, nlp = variant
    problem = problems[1]
    cold = nlp.solve(problem)
    assert cold.success and cold.status in SUCCESS
    assert max_violation(cold.controls, problem.u_prev, settings) <= 1e-7
    # the native objective at the solution is the JAX cost there
    assert abs(cold.cost - evaluate_cost(cold.controls, problem, None, settings)) <= (
        1e-9 * abs(cold.cost))
    warm = nlp.solve(problem, warm=cold)
    assert warm.success
    assert warm.iterations <= cold.iterations
    assert warm.cost <= cold.cost * (1 + 1e-6)


@pytest.mark.parametrize("variant", ["circles"], indirect=True)  # one footprint: CPU
def test_single_multiple_and_stagewise_layouts_reach_the_same_optimum(variant):
    settings, problems, multiple = variant
    problem = problems[1]
    b = multiple.solve(problem)
    for shooting in ("single", "stagewise"):
        nlp = NativeNLP.for_problem(settings, IpoptSettings(shooting=shooting), problem)
        a = nlp.solve(problem)
        assert a.success and b.success
        assert abs(a.cost - b.cost) <= 1e-4 * abs(b.cost)
        assert nlp.solve(problem, warm=a).success  # each layout's warm shift


@pytest.mark.parametrize("variant", ["circles"], indirect=True)  # one footprint: CPU
@pytest.mark.skipif(not casadi.has_nlpsol("fatrop"), reason="this CasADi build has no fatrop")
def test_fatrop_on_the_stagewise_layout_reaches_ipopts_optimum(variant):
    """The stage-wise layout (states carry the previous command, x0 an equality) passes
    fatrop's structure and stage-Hessian checks, and fatrop lands on multiple-shooting Ipopt's
    optimum (same NLP), cold and warm-started (the stage-wise warm shift)."""
    settings, problems, nlp = variant
    problem = problems[1]
    fatrop = NativeNLP.for_problem(settings, IpoptSettings(shooting="stagewise", solver="fatrop"),
                                   problem)
    ipopt, cold = nlp.solve(problem), fatrop.solve(problem)
    assert ipopt.success and cold.success and cold.status == "fatrop_0"
    assert max_violation(cold.controls, problem.u_prev, settings) <= 1e-7
    assert abs(cold.cost - ipopt.cost) <= 1e-6 * abs(ipopt.cost)
    warm = fatrop.solve(problem, warm=cold)
    assert warm.success and abs(warm.cost - ipopt.cost) <= 1e-6 * abs(ipopt.cost)


def test_a_hessian_coupling_two_stages_is_refused_for_fatrop():
    """fatrop would drop Hessian entries outside its stage blocks: check_stage_hessian refuses
    them (z = [s_0, u_0 | s_1, u_1 | s_2], stride 7, horizon 2)."""
    from types import SimpleNamespace

    sym = SimpleNamespace(z=casadi.SX.sym("z", 19), stride=7)
    inside = casadi.Sparsity.triplet(19, 19, [0, 5, 8, 14], [6, 5, 13, 18])
    check_stage_hessian(inside, sym, 2)  # entries within stages 0, 0, 1, 2
    coupled = casadi.Sparsity.triplet(19, 19, [5, 0], [12, 1])  # u_0 with u_1
    with pytest.raises(JaxwheelError, match=r"couples stages \(1 entries, first at z\[5\], z\[12\]"):
        check_stage_hessian(coupled, sym, 2)


def test_bad_input_is_a_config_error(robot):
    with pytest.raises(ConfigError, match="backend"):
        IpoptSettings(backend="xyz")
    with pytest.raises(ConfigError, match="shooting"):
        IpoptSettings(shooting="double")
    with pytest.raises(ConfigError, match="fatrop needs shooting=stagewise"):
        IpoptSettings(solver="fatrop", shooting="multiple")
    with pytest.raises(ConfigError, match=r"ipopt.max_grid_cells: .* 2000 x 1000 = 2000000 cells"):
        check_grid((2000, 1000), IpoptSettings())
