"""The MPC cost: breakdown, rollouts vs the robot model, SDF lookups vs sdf_query, terms."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from jaxwheel.control.config import ControllerConfig
from jaxwheel.control.controller import SlerpMPCController
from jaxwheel.control.cost import (
    TERM_NAMES,
    TERMS,
    CostWeights,
    MovingObstacles,
    cost_terms,
    field_distance,
    footprint_clearance,
    moving_obstacle_cost,
    mpc_cost,
    pack_sdf,
    predict_states,
    rollout_soa,
    step_margins,
)
from jaxwheel.control.reference import build_reference
from jaxwheel.maps.sdf import sdf_query
from jaxwheel.robot import rollout, wrap_angle
from tests.control.conftest import controller_problem, make_sdf, straight_path

N = 12


@pytest.fixture(scope="module")
def setup(robot):
    cfg = ControllerConfig(horizon=N, solver=dict(n_samples=0, n_iters=0),
                           safety=dict(horizon_s=1.0))
    ctl = SlerpMPCController(cfg, robot)
    sdf = make_sdf(boxes=[(2.0, 2.3, 0.8, 1.2)])
    path = straight_path(0.0, 10.0, 1.0)
    pose = np.array([1.2, 1.05, 0.05])
    ref = build_reference(path, pose, path[-1], N, cfg.dt, 0.3, 0.15, 1.0)
    problem = controller_problem(ctl, pose, [0.1, 0.0], ref.poses, sdf, path[-1])
    cost = jax.jit(lambda u, p: mpc_cost(u, p, p.weights, ctl.settings.cost))
    return ctl, sdf, problem, cost


def random_controls(seed, shape=(N, 2)):
    rng = np.random.default_rng(seed)
    return jnp.asarray(rng.uniform([-0.2, -0.2], [0.4, 0.2], size=shape), jnp.float32)


def test_breakdown_sums_to_total_and_has_every_term(setup):
    _, _, problem, cost = setup
    for seed in range(3):
        total, terms = cost(random_controls(seed), problem)
        assert set(terms) == set(TERM_NAMES)
        assert float(total) == pytest.approx(sum(float(v) for v in terms.values()), rel=1e-6)
        assert all(float(v) >= 0 for v in terms.values())


def test_batched_cost_equals_per_sequence_cost(setup):
    ctl, _, problem, cost = setup
    u = random_controls(7, (5, N, 2))
    batched = jax.jit(cost_terms, static_argnums=3)(u, problem, problem.weights,
                                                    ctl.settings.cost)
    for i in range(5):
        _, single = cost(u[i], problem)
        for k in TERM_NAMES:
            assert float(batched[k][i]) == pytest.approx(float(single[k]), rel=1e-5, abs=1e-7)


# Compiled once (in float64 inside enable_x64) for every drawn example, instead of op by op.
_predict_states = jax.jit(predict_states, static_argnums=2)
_rollout = jax.jit(rollout, static_argnums=2)
_rollout_soa = jax.jit(rollout_soa, static_argnums=3, static_argnames="w_abs_max")
_footprint_clearance = jax.jit(footprint_clearance, static_argnums=2)


@given(st.integers(0, 10_000))
def test_predict_states_equals_robot_rollout(seed):
    rng = np.random.default_rng(seed)
    x0 = rng.uniform([-5, -5, -np.pi], [5, 5, np.pi])
    u = rng.uniform([-0.2, -0.5], [0.4, 0.5], size=(20, 2))
    with jax.enable_x64(True):
        x0, u = jnp.asarray(x0), jnp.asarray(u)
        fast = _predict_states(x0, u, 0.1)
        ref = _rollout(x0, u, 0.1)
        np.testing.assert_allclose(fast[:, :2], ref[:, :2], atol=1e-10)
        np.testing.assert_allclose(wrap_angle(fast[:, 2] - ref[:, 2]), 0.0, atol=1e-10)


@given(st.integers(0, 10_000))
def test_polynomial_rollout_equals_robot_rollout(seed):
    """With |w| dt / 2 <= 0.1 the rollout uses Taylor polynomials for the half-turn."""
    rng = np.random.default_rng(seed)
    x0 = rng.uniform([-5, -5, -np.pi], [5, 5, np.pi])
    u = rng.uniform([-0.2, -0.5], [0.4, 0.5], size=(20, 2))
    with jax.enable_x64(True):
        x0, u = jnp.asarray(x0), jnp.asarray(u)
        r = _rollout_soa(x0, u[:, 0], u[:, 1], 0.1, w_abs_max=0.5)
        ref = _rollout(x0, u, 0.1)[1:]
        np.testing.assert_allclose(r.x, ref[:, 0], atol=1e-12)
        np.testing.assert_allclose(r.y, ref[:, 1], atol=1e-12)
        np.testing.assert_allclose(wrap_angle(r.heading - ref[:, 2]), 0.0, atol=1e-12)


def test_field_distance_equals_sdf_query():
    sdf = make_sdf(boxes=[(1.0, 1.5, 1.0, 2.0), (4.0, 4.2, 0.0, 3.0)], shape=(70, 110),
                   origin=(-0.3, 0.2, 0.0))
    field = pack_sdf(sdf)
    rng = np.random.default_rng(0)
    pts = jnp.asarray(rng.uniform([-1.0, -0.5], [6.5, 4.5], size=(2000, 2)), jnp.float32)
    np.testing.assert_allclose(field_distance(field, pts), sdf_query(sdf, pts), atol=1e-5)
    # Rotated grid origin too.
    rotated = make_sdf(boxes=[(1.0, 1.5, 1.0, 2.0)], shape=(40, 60), origin=(0.5, -0.5, 0.3))
    np.testing.assert_allclose(
        field_distance(pack_sdf(rotated), pts), sdf_query(rotated, pts), atol=1e-5
    )


def test_obstacle_term_is_zero_far_from_obstacles_and_grows_into_them(setup):
    ctl, sdf, problem, cost = setup
    settings = ctl.settings.cost
    stand = jnp.zeros((N, 2))
    far = problem._replace(x0=jnp.asarray([6.0, 1.0, 0.0]))
    assert float(cost(stand, far)[1]["obstacle"]) == 0.0
    values = []
    # Front circle (reach x + 0.915) 1, 3 and 5 cm inside the obstacle margin of the box at x = 2
    # (standing still: the margin at zero speed, cost.min_obstacle_margin).
    margin = settings.min_obstacle_margin
    for depth in (0.01, 0.03, 0.05):
        x = 2.0 - 0.915 - margin + depth
        p = problem._replace(x0=jnp.asarray([x, 1.0, 0.0]))
        values.append(float(cost(stand, p)[1]["obstacle"]))
        clear = _footprint_clearance(p.field, _predict_states(p.x0, stand, 0.1), settings)
        expected = float(p.weights.obstacle) * float(
            jnp.sum(jnp.maximum(margin - clear[1:], 0.0) ** 2)
        )
        # float32 sums over steps and circles computed along two code paths: ~1e-5 relative.
        assert values[-1] == pytest.approx(expected, rel=1e-4, abs=1e-9)
    assert values[0] < values[1] < values[2]


def test_zero_weights_switch_terms_off(setup):
    _, _, problem, cost = setup
    zero = CostWeights(*(jnp.asarray(0.0) for _ in CostWeights._fields))
    total, terms = cost(random_controls(3), problem._replace(weights=zero))
    assert float(total) == 0.0
    one = zero._replace(beta=jnp.asarray(1.0))
    u = random_controls(4)
    assert float(cost(u, problem._replace(weights=one))[0]) == pytest.approx(
        float(jnp.sum(u[:, 0] ** 2)), rel=1e-6
    )


def test_each_weight_multiplies_exactly_its_term_of_the_table(setup):
    """TERMS names the weight of every term: weight 1 on one field, 0 on the others, leaves
    exactly that field's term (and the table covers every CostWeights field once)."""
    _, _, problem, cost = setup
    assert sorted(w for w, _ in TERMS.values()) == sorted(CostWeights._fields)
    assert TERM_NAMES == tuple(TERMS)
    zero = CostWeights(*(jnp.asarray(0.0) for _ in CostWeights._fields))
    u = random_controls(5)
    _, full = cost(u, problem)
    for name, (weight, _) in TERMS.items():
        one = zero._replace(**{weight: jnp.asarray(1.0)})
        _, terms = cost(u, problem._replace(weights=one))
        others = [float(v) for k, v in terms.items() if k != name]
        assert others == [0.0] * (len(TERMS) - 1), name
        assert float(terms[name]) * float(getattr(problem.weights, weight)) == pytest.approx(
            float(full[name]), rel=1e-6), name


def test_moving_obstacle_hook(setup):
    ctl, _, problem, cost = setup
    stand = jnp.zeros((N, 2))
    k = problem.moving.mask.shape[0]
    centres = jnp.zeros((k, N + 1, 2)).at[0].set(jnp.asarray([1.9, 1.05]))  # 0.2 m ahead of nose
    moving = MovingObstacles(centres=centres, radii=jnp.full((k,), 0.2), mask=jnp.zeros((k,)))
    assert float(cost(stand, problem._replace(moving=moving))[1]["moving_obstacle"]) == 0.0
    moving = moving._replace(mask=moving.mask.at[0].set(1.0))
    assert float(cost(stand, problem._replace(moving=moving))[1]["moving_obstacle"]) > 0.0


def test_cost_gradients_are_finite(setup):
    _, _, problem, _ = setup
    ctl = setup[0]

    def f(u, w):
        return mpc_cost(u, problem, w, ctl.settings.cost)[0]

    gu, gw = jax.jit(jax.grad(f, argnums=(0, 1)))(jnp.zeros((N, 2)), problem.weights)
    assert np.all(np.isfinite(gu))
    assert all(np.isfinite(float(g)) for g in gw)


def test_moving_term_alone_and_the_static_terms_add_up_to_the_cost(setup):
    # The solver differentiates the static terms and the moving term separately (the moving
    # term's gradient inside one cond): values and gradients must add up to the whole cost's.
    ctl, _, problem, _ = setup
    settings = ctl.settings.cost
    k = problem.moving.mask.shape[0]
    t = jnp.arange(N + 1)[:, None] * 0.1
    centres = jnp.zeros((k, N + 1, 2)).at[0].set(jnp.asarray([2.2, 1.0]) - t * jnp.asarray([0.5, 0.0]))
    mask = jnp.zeros((k,)).at[0].set(1.0)
    people = problem._replace(moving=MovingObstacles(centres, jnp.full((k,), 0.25), mask))
    u = random_controls(3, (4, N, 2))

    def whole(u):
        return jnp.sum(sum(cost_terms(u, people, people.weights, settings).values()))

    def split(u):
        static = cost_terms(u, people, people.weights, settings, include_moving=False)
        return (jnp.sum(sum(static.values())),
                jnp.sum(moving_obstacle_cost(u, people, people.weights, settings)))

    static, moving = jax.jit(split)(u)
    assert float(moving) > 0.0
    no_moving = jax.jit(cost_terms, static_argnums=3, static_argnames="include_moving")(
        u, people, people.weights, settings, include_moving=False)
    assert float(jnp.max(jnp.abs(no_moving["moving_obstacle"]))) == 0.0
    assert float(static + moving) == pytest.approx(float(jax.jit(whole)(u)), rel=1e-6)
    g_whole = jax.jit(jax.grad(whole))(u)
    g_split = jax.jit(lambda u: jax.grad(lambda u: split(u)[0])(u)
                      + jax.grad(lambda u: split(u)[1])(u))(u)
    np.testing.assert_allclose(g_split, g_whole, rtol=1e-5, atol=1e-5)


def test_small_and_large_batches_give_the_same_obstacle_term(setup):
    # Small batches look the footprint circles up in one concatenated lookup, large ones per
    # circle (a speed choice by batch size): the same values either way.
    from jaxwheel.control import cost as cost_module

    ctl, _, problem, _ = setup
    big = cost_module._OBSTACLE_CONCAT_MAX_BATCH + 6
    rng = np.random.default_rng(5)
    # Sequences driving into the box ahead, so that the obstacle term is not zero.
    u = jnp.asarray(rng.uniform([0.2, -0.1], [0.4, 0.1], size=(big, N, 2)), jnp.float32)
    terms = jax.jit(cost_terms, static_argnums=3)
    large = terms(u, problem, problem.weights, ctl.settings.cost)["obstacle"]
    small = terms(u[:4], problem, problem.weights, ctl.settings.cost)["obstacle"]
    assert float(jnp.max(large[:4])) > 0.0
    np.testing.assert_allclose(small, large[:4], rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("batch", [4, 70])
def test_obstacle_term_equals_world_frame_clearance_on_a_rotated_grid(setup, batch):
    # The cost maps poses into the grid once and adds each circle's offset there (not via world
    # circle centres and field_distance); a rotated grid and an off-axis circle (oy != 0)
    # exercise every term of that map. Both lookup paths (concatenated, per circle) are covered.
    import dataclasses

    ctl, _, problem, _ = setup
    settings = dataclasses.replace(
        ctl.settings.cost, circle_offsets=((-0.2, 0.0), (0.3, 0.12), (0.7, -0.05)))
    rotated = make_sdf(boxes=[(2.0, 2.3, 0.6, 1.4)], shape=(60, 90), origin=(0.4, -0.6, 0.35))
    p = problem._replace(field=pack_sdf(rotated))
    rng = np.random.default_rng(11)
    u = jnp.asarray(rng.uniform([0.2, -0.2], [0.4, 0.2], size=(batch, N, 2)), jnp.float32)
    got, clear = jax.jit(lambda u: (
        cost_terms(u, p, p.weights, settings)["obstacle"],
        footprint_clearance(p.field, predict_states(p.x0, u, settings.dt), settings)))(u)
    margins = step_margins(u[..., 0], u[..., 1], settings.obstacle_margin,
                           settings.min_obstacle_margin, settings)  # (batch, N): the speed curve
    expected = float(p.weights.obstacle) * jnp.sum(
        jnp.maximum(margins[..., None] - clear[:, 1:], 0.0) ** 2, axis=(-2, -1))
    assert float(jnp.min(expected)) > 0.0
    np.testing.assert_allclose(got, expected, rtol=2e-4, atol=1e-6)


@pytest.mark.parametrize("batch", [4, 70])
def test_moving_term_of_several_discs_equals_the_clearance_formula(setup, batch):
    # cost_terms evaluates the moving term disc by disc, moving_obstacle_cost (the solver's
    # gradient) vectorised over discs: both equal the hinge on moving_clearance, with a masked
    # disc that sits where it would count if it were present.
    from jaxwheel.control.cost import moving_clearance

    ctl, _, problem, _ = setup
    settings = ctl.settings.cost
    k = problem.moving.mask.shape[0]
    t = jnp.arange(N + 1)[:, None] * 0.1
    centres = jnp.zeros((k, N + 1, 2))
    for j, (start, vel) in enumerate([((2.4, 1.0), (-0.4, 0.0)), ((1.6, 1.6), (0.0, -0.3)),
                                      ((2.0, 0.4), (0.1, 0.2)), ((1.8, 1.0), (0.0, 0.0))]):
        centres = centres.at[j].set(jnp.asarray(start) + t * jnp.asarray(vel))
    mask = jnp.zeros((k,)).at[:3].set(1.0)  # disc 3 is masked
    radii = jnp.full((k,), 0.25).at[1].set(0.4)
    people = problem._replace(moving=MovingObstacles(centres, radii, mask))
    u = random_controls(8, (batch, N, 2))

    @jax.jit
    def forms(u):
        evaluated = cost_terms(u, people, people.weights, settings)["moving_obstacle"]
        for_gradient = moving_obstacle_cost(u, people, people.weights, settings)
        clear = moving_clearance(predict_states(people.x0, u, settings.dt), people.moving,
                                 settings)
        return evaluated, for_gradient, clear

    evaluated, for_gradient, clear = forms(u)
    hinge = np.maximum(settings.moving_margin - np.asarray(clear)[:, 1:], 0.0) ** 2
    expected = float(people.weights.moving_obstacle) * np.einsum("bnck,k->b", hinge, mask)
    assert float(np.min(expected)) > 0.0
    np.testing.assert_allclose(evaluated, expected, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(for_gradient, expected, rtol=1e-4, atol=1e-6)
    if batch > 4:
        return  # (the gradients once: they do not depend on the lookup path)
    g_eval, g_grad = jax.jit(lambda u: (
        jax.grad(lambda u: jnp.sum(cost_terms(u, people, people.weights,
                                              settings)["moving_obstacle"]))(u),
        jax.grad(lambda u: jnp.sum(moving_obstacle_cost(u, people, people.weights,
                                                        settings)))(u)))(u)
    np.testing.assert_allclose(g_eval, g_grad, rtol=1e-4, atol=1e-5)
