"""The solver: exact bounds, tracking, obstacle safety, determinism, gradients vs finite differences."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from jaxwheel.control.config import ControllerConfig
from jaxwheel.control.controller import SlerpMPCController
from jaxwheel.control.cost import total_cost
from jaxwheel.control.mpc import (
    STATUS_CODES,
    decode,
    encode,
    init_state,
    project,
    solve_mpc,
)
from jaxwheel.control.reference import build_reference
from jaxwheel.robot import footprint_polygon_world
from tests.control.conftest import controller_problem, make_sdf, straight_path

N = 16
BOX = (3.0, 3.3, 0.9, 1.2)  # an obstacle next to / on the reference path y = 1


@pytest.fixture(scope="module")
def ctl(robot):
    cfg = ControllerConfig(horizon=N, solver=dict(n_samples=32, n_iters=15),
                           safety=dict(horizon_s=1.2))
    return SlerpMPCController(cfg, robot)


@pytest.fixture(scope="module")
def sdf():
    return make_sdf(boxes=[BOX])


def problem_at(ctl, sdf, pose, path, u_prev=(0.0, 0.0), goal=None):
    goal = path[-1] if goal is None else goal
    cfg = ctl.cfg
    r = cfg.reference
    ref = build_reference(path, pose, goal, cfg.horizon, cfg.dt, r.nominal_speed,
                          r.goal_decel, r.heading_blend_distance)
    return controller_problem(ctl, pose, u_prev, ref.poses, sdf, goal)


def inside_box(points, box, tol=0.0):
    x0, x1, y0, y1 = box
    x, y = points[..., 0], points[..., 1]
    return (x > x0 - tol) & (x < x1 + tol) & (y > y0 - tol) & (y < y1 + tol)


def footprint_points(poses, robot, n=9):
    """Points densely covering the footprint rectangle at poses (T, 3) -> (T, n*n, 2)."""
    corners = np.asarray(footprint_polygon_world(jnp.asarray(poses), robot))  # (T, 4, 2)
    a, b = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
    a, b = a.ravel()[:, None], b.ravel()[:, None]
    p0, p1, p3 = corners[:, None, 0], corners[:, None, 1], corners[:, None, 3]
    return p0 + a * (p1 - p0) + b * (p3 - p0)


_decode = jax.jit(decode, static_argnums=2)
_project = jax.jit(project, static_argnums=2)


@pytest.mark.parametrize("accel", [True, False])
@given(z=st.lists(st.floats(-50, 50), min_size=2 * N, max_size=2 * N),
       u_prev=st.tuples(st.floats(-0.2, 0.4), st.floats(-0.2, 0.2)))
def test_bounds_and_rate_limits_hold_exactly(ctl, robot, accel, z, u_prev):
    settings = ctl.settings if accel else dataclasses.replace(ctl.settings, dv_max=None,
                                                              dw_max=None)
    u_prev = jnp.asarray(u_prev, jnp.float32)
    z = jnp.asarray(z, jnp.float32).reshape(N, 2)
    lo = np.float32([robot.v_min, robot.w_min])  # the bounds as float32 numbers
    hi = np.float32([robot.v_max, robot.w_max])
    for u in (_decode(z, u_prev, settings), _project(z, u_prev, settings)):
        u = np.asarray(u)
        assert np.all(u >= lo) and np.all(u <= hi)
        if accel:
            rate = np.abs(np.diff(np.vstack([np.asarray(u_prev), u]), axis=0))
            assert np.all(rate[:, 0] <= settings.dv_max * (1 + 1e-5))
            assert np.all(rate[:, 1] <= settings.dw_max * (1 + 1e-5))


def test_encode_inverts_decode_for_feasible_controls(ctl):
    u_prev = jnp.asarray([0.1, 0.0])
    target = jnp.asarray(np.random.default_rng(0).uniform(-0.3, 0.5, (N, 2)), jnp.float32)
    u = project(target, u_prev, ctl.settings)
    back = decode(encode(u, u_prev, ctl.settings), u_prev, ctl.settings)
    np.testing.assert_allclose(back, u, atol=2e-3)  # tanh is clipped at 0.999


def test_tracks_a_straight_path(ctl, free_sdf):
    path = straight_path(0.0, 10.0, 1.0)
    problem = problem_at(ctl, free_sdf, [1.0, 1.0, 0.0], path, u_prev=(0.3, 0.0))
    result, _ = solve_mpc(problem, init_state(N), jax.random.PRNGKey(0), ctl.settings)
    assert int(result.status) == STATUS_CODES["ok"]
    assert float(result.command[0]) > 0.25
    assert abs(float(result.command[1])) < 0.02
    pred = np.asarray(result.states)
    np.testing.assert_allclose(pred[:, 1], 1.0, atol=0.02)
    np.testing.assert_allclose(pred[:, 0], np.asarray(problem.reference)[:, 0], atol=0.1)


def test_follows_a_turn(ctl, free_sdf):
    # Reference: a left arc of radius 1.5 m (v = 0.3, w = 0.2) from the robot's pose.
    t = np.linspace(0.0, 10.0, 201)
    path = np.stack([1.0 + 1.5 * np.sin(0.2 * t), 1.5 * (1 - np.cos(0.2 * t)) + 0.5, 0.2 * t], -1)
    problem = problem_at(ctl, free_sdf, [1.0, 0.5, 0.0], path, u_prev=(0.3, 0.1))
    result, _ = solve_mpc(problem, init_state(N), jax.random.PRNGKey(0), ctl.settings)
    pred, ref = np.asarray(result.states), np.asarray(problem.reference)
    assert float(result.command[1]) > 0.1
    assert np.max(np.hypot(*(pred[:, :2] - ref[:, :2]).T)) < 0.05


def test_solution_never_predicts_a_collision(ctl, sdf, robot):
    """Random start poses around the box: every 'ok' prediction keeps the rectangle outside it."""
    rng = np.random.default_rng(1)
    path = straight_path(0.0, 10.0, 1.0)
    n_ok = 0
    for i in range(12):
        pose = np.array([rng.uniform(1.6, 2.2), rng.uniform(0.6, 1.5), rng.uniform(-0.4, 0.4)])
        if inside_box(footprint_points(pose[None], robot), BOX).any():
            continue
        problem = problem_at(ctl, sdf, pose, path, u_prev=(rng.uniform(0, 0.4), 0.0))
        result, _ = solve_mpc(problem, init_state(N), jax.random.PRNGKey(i), ctl.settings)
        if int(result.status) != STATUS_CODES["ok"]:
            continue
        n_ok += 1
        window = np.asarray(result.states)[: ctl.cfg.safety_steps + 1]
        assert not inside_box(footprint_points(window, robot), BOX).any()
        assert float(result.clearance) >= 0.0
    assert n_ok >= 6


def test_same_key_same_result(ctl, sdf):
    problem = problem_at(ctl, sdf, [2.0, 1.0, 0.0], straight_path(0.0, 10.0, 1.0), (0.2, 0.0))
    a, _ = solve_mpc(problem, init_state(N), jax.random.PRNGKey(3), ctl.settings)
    b, _ = solve_mpc(problem, init_state(N), jax.random.PRNGKey(3), ctl.settings)
    np.testing.assert_array_equal(np.asarray(a.controls), np.asarray(b.controls))
    assert float(a.cost) == float(b.cost)


def test_nan_problem_gives_status_nan_and_zero_command(ctl, sdf):
    problem = problem_at(ctl, sdf, [2.0, 1.0, 0.0], straight_path(0.0, 10.0, 1.0))
    problem = problem._replace(x0=jnp.asarray([jnp.nan, 1.0, 0.0]))
    result, state = solve_mpc(problem, init_state(N), jax.random.PRNGKey(0), ctl.settings)
    assert int(result.status) == STATUS_CODES["nan"]
    np.testing.assert_array_equal(np.asarray(result.command), 0.0)
    assert not bool(state.valid)


def test_solution_is_no_worse_than_the_shifted_warm_start(ctl, sdf):
    """The warm start (previous solution shifted one step) is a candidate: never worse."""
    path = straight_path(0.0, 10.0, 1.0)
    problem = problem_at(ctl, sdf, [1.0, 1.0, 0.0], path, u_prev=(0.3, 0.0))
    rng = np.random.default_rng(5)
    previous = jnp.asarray(rng.uniform([0.0, -0.1], [0.4, 0.1], size=(N, 2)), jnp.float32)
    state = init_state(N)._replace(controls=previous, valid=jnp.asarray(True))
    result, _ = solve_mpc(problem, state, jax.random.PRNGKey(0), ctl.settings)
    shifted = project(jnp.concatenate([previous[1:], previous[-1:]]), problem.u_prev,
                      ctl.settings)
    warm_cost = total_cost(shifted, problem, problem.weights, ctl.settings.cost)
    assert float(result.cost) <= float(warm_cost) * (1 + 1e-5)


def _to64(tree):
    return jax.tree.map(
        lambda a: jnp.asarray(a, jnp.float64) if jnp.issubdtype(jnp.asarray(a).dtype, jnp.floating)
        else a, tree)


def test_gradient_wrt_weights_matches_finite_differences(ctl, sdf):
    """d(solved cost)/d(weights) and d(first command)/d(weights) through the unrolled solve."""
    settings = dataclasses.replace(ctl.settings, n_samples=8, n_iters=10)
    problem = problem_at(ctl, sdf, [1.5, 1.1, 0.1], straight_path(0.0, 10.0, 1.0), (0.2, 0.05))
    with jax.enable_x64(True):
        problem = _to64(problem)
        state = _to64(init_state(N))
        key = jax.random.PRNGKey(0)

        def f(weights):
            result, _ = solve_mpc(problem._replace(weights=weights), state, key, settings)
            return jnp.stack([result.cost, result.command[0], result.command[1]])

        jac = jax.jacrev(f)(problem.weights)
        for name in ("lambda_", "beta", "gamma", "terminal", "obstacle"):
            w = getattr(problem.weights, name)
            eps = 1e-4 * float(w)
            hi = np.asarray(f(problem.weights._replace(**{name: w + eps})))
            lo = np.asarray(f(problem.weights._replace(**{name: w - eps})))
            fd = (hi - lo) / (2 * eps)
            np.testing.assert_allclose(np.asarray(getattr(jac, name)), fd, rtol=2e-3, atol=1e-7,
                                       err_msg=name)
        assert abs(float(jac.lambda_[0])) > 0  # the cost does depend on the weights


def test_refine_keep_shortens_warm_started_solves_only(ctl, sdf):
    """refine_keep lets the leaders alone hold the early stop back, on warm starts only."""
    problem = problem_at(ctl, sdf, [2.0, 1.0, 0.0], straight_path(0.0, 10.0, 1.0), (0.2, 0.0))
    off = dataclasses.replace(ctl.settings, refine_keep=0, n_iters=40)
    on = dataclasses.replace(off, refine_keep=1, refine_keep_after=0)
    key = jax.random.PRNGKey(1)
    cold_off, state = solve_mpc(problem, init_state(N), key, off)
    cold_on, _ = solve_mpc(problem, init_state(N), key, on)
    np.testing.assert_array_equal(np.asarray(cold_on.controls), np.asarray(cold_off.controls))
    assert int(cold_on.iterations) == int(cold_off.iterations)
    # The next cycle, warm-started from the first one's solution.
    warm_off, _ = solve_mpc(problem, state, key, off)
    warm_on, _ = solve_mpc(problem, state, key, on)
    assert int(warm_on.iterations) < int(warm_off.iterations)
    assert float(warm_on.cost) <= 1.01 * float(warm_off.cost)


def test_both_lbfgs_forms_find_the_same_solution(ctl, sdf):
    """The compact L-BFGS direction equals optax's two-loop one (tests/control/test_lbfgs.py);
    in float32 the solves may part after many iterations, so the costs are compared."""
    problem = problem_at(ctl, sdf, [2.0, 1.0, 0.0], straight_path(0.0, 10.0, 1.0), (0.2, 0.0))
    costs = {}
    for form in ("compact", "two_loop"):
        settings = dataclasses.replace(ctl.settings, lbfgs_form=form)
        result, state = solve_mpc(problem, init_state(N), jax.random.PRNGKey(4), settings)
        warm, _ = solve_mpc(problem, state, jax.random.PRNGKey(5), settings)
        assert int(result.status) == STATUS_CODES["ok"]
        costs[form] = (float(result.cost), float(warm.cost))
    np.testing.assert_allclose(costs["compact"], costs["two_loop"], rtol=2e-3)


def test_run_time_loop_and_differentiated_loop_agree(ctl, sdf):
    """solve_mpc runs its iterations as a while_loop and differentiates the same iterations as
    scans of refine_block-sized blocks (a custom VJP): under jax.vjp the scans give the primal,
    which must be the while_loop's solution, cold and warm-started, whatever the block size (4
    does not divide n_iters = 15, so the last block must stop at n_iters; the gradient test
    below runs the dividing default of 5). The two are different
    XLA programs of the same float32 iterations: equal to rounding (~1e-5 after 15 L-BFGS
    steps; measured 2.2e-6 on controls of ~0.16), the same number of iterations exactly."""
    problem = problem_at(ctl, sdf, [2.0, 1.0, 0.0], straight_path(0.0, 10.0, 1.0), (0.2, 0.0))
    key = jax.random.PRNGKey(6)
    run_time = dataclasses.replace(ctl.settings, refine_keep=0)
    _, state = solve_mpc(problem, init_state(N), key, run_time)
    starts = (init_state(N), state)
    plains = [solve_mpc(problem, start, key, run_time)[0] for start in starts]
    for block in (4,):
        settings = dataclasses.replace(run_time, refine_block=block)

        def solved(weights, start, settings=settings):
            result = solve_mpc(problem._replace(weights=weights), start, key, settings)[0]
            return result.controls, result.iterations

        for start, plain in zip(starts, plains, strict=True):
            controls, iterations = jax.vjp(lambda w, s=start: solved(w, s), problem.weights)[0]
            assert int(iterations) == int(plain.iterations) > 1
            assert int(iterations) <= settings.n_iters
            np.testing.assert_allclose(np.asarray(controls), np.asarray(plain.controls),
                                       atol=1e-5)


def _with_a_person(problem, settings):
    from jaxwheel.control.cost import MovingObstacles

    k = problem.moving.mask.shape[0]
    t = jnp.arange(N + 1)[:, None] * settings.cost.dt
    centres = jnp.zeros((k, N + 1, 2)).at[0].set(jnp.asarray([3.0, 1.1]) - t * jnp.asarray([0.4, 0.0]))
    return problem._replace(moving=MovingObstacles(
        centres, jnp.full((k,), 0.3), jnp.zeros((k,)).at[0].set(1.0)))


def test_adam_refinement_with_a_person_equals_adam_on_the_whole_cost(ctl, sdf):
    """The Adam refinement takes the moving term's value and gradient in a cond of their own;
    its iterates must be those of optax.adam on the whole cost's value and gradient."""
    import optax

    from jaxwheel.control.cost import cost_terms
    from jaxwheel.control.mpc import RefineCarry, refine_adam

    settings = dataclasses.replace(ctl.settings, optimizer="adam", n_iters=12)
    problem = problem_at(ctl, sdf, [1.5, 1.0, 0.0], straight_path(0.0, 10.0, 1.0), (0.2, 0.0))
    problem = _with_a_person(problem, settings)
    z0 = jnp.asarray(np.random.default_rng(2).normal(0.0, 0.3, (3, N, 2)), jnp.float32)
    best = jax.jit(lambda z, p: refine_adam(z, p, settings))(z0, problem)
    assert isinstance(best, RefineCarry) and best.z.shape == z0.shape
    assert int(best.count) == settings.n_iters

    def whole(z):
        c = total_cost(decode(z, problem.u_prev, settings), problem, problem.weights, settings.cost)
        return jnp.sum(c), c

    optimizer = optax.adam(settings.learning_rate, eps_root=1e-12)
    step = jax.jit(jax.value_and_grad(whole, has_aux=True))
    z, state, best_c = z0, optimizer.init(z0), np.full(3, np.inf)
    for _ in range(settings.n_iters + 1):
        (_, c), g = step(z)
        best_c = np.minimum(best_c, np.asarray(c))
        updates, state = optimizer.update(g, state, z)
        z = optax.apply_updates(z, updates)
    person = jax.jit(lambda z: cost_terms(decode(z, problem.u_prev, settings), problem,
                                          problem.weights, settings.cost)["moving_obstacle"])(z0)
    assert float(jnp.min(person)) > 0.0  # the person counts in every start
    np.testing.assert_allclose(best.cost, best_c, rtol=1e-4)
    # The returned terms are those of the returned iterates.
    np.testing.assert_allclose(np.sum(best.terms, -1), best.cost, rtol=1e-6)


def test_line_search_refines_with_another_direction(ctl, sdf):
    """The line search around another optax transformation (the docs' "swap the optimizer"):
    optax.adam's step as the direction, and one that always points uphill, which the gradient
    fallback must turn into descent. Accepted steps only lower the cost; the terms are the
    returned iterates'."""
    import optax

    from jaxwheel.control.mpc import RefineCarry, refine_line_search

    settings = dataclasses.replace(ctl.settings, n_iters=8)
    problem = problem_at(ctl, sdf, [1.5, 1.0, 0.0], straight_path(0.0, 10.0, 1.0), (0.2, 0.0))
    z0 = jnp.asarray(np.random.default_rng(3).normal(0.0, 0.3, (3, N, 2)), jnp.float32)

    def cost(z):
        return total_cost(decode(z, problem.u_prev, settings), problem, problem.weights,
                          settings.cost)

    c0 = np.asarray(jax.jit(cost)(z0))
    directions = {"adam step": optax.chain(optax.adam(settings.learning_rate), optax.scale(-1.0)),
                  "uphill": optax.scale(-1.0)}
    for name, direction in directions.items():
        best = jax.jit(lambda z, p, d=direction: refine_line_search(
            z, p, settings, d, (1.0, 0.25, 0.05)))(z0, problem)
        assert isinstance(best, RefineCarry) and best.z.shape == z0.shape, name
        assert 1 <= int(best.count) <= settings.n_iters, name
        assert np.all(np.asarray(best.cost) < c0), name
        np.testing.assert_allclose(best.cost, jax.jit(cost)(best.z), rtol=1e-5, err_msg=name)
