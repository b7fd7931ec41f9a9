"""Unicycle kinematics: exact arc vs closed form, pytransform3d's screw exponential and RK4."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import pytransform3d.transformations as pt
from hypothesis import example, given
from hypothesis import strategies as st

from jaxwheel.robot import rollout, unicycle_step, unicycle_step_rk4, wrap_angle

finite = st.floats(-3.0, 3.0, allow_nan=False)


def closed_form(state, control, dt):
    """Eq. 1 integrated by hand for w != 0 (numpy, float64)."""
    x, y, th = state
    v, w = control
    th1 = th + w * dt
    return np.array(
        [x + v / w * (np.sin(th1) - np.sin(th)), y - v / w * (np.cos(th1) - np.cos(th)), th1]
    )


def angle_diff(a, b):
    return np.abs(np.angle(np.exp(1j * (np.asarray(a) - np.asarray(b)))))


@given(
    x=finite,
    y=finite,
    th=st.floats(-np.pi, np.pi),
    v=finite,
    w=st.floats(0.05, 2.0),
    sign=st.sampled_from([-1.0, 1.0]),
    dt=st.floats(0.01, 2.0),
)
def test_exact_matches_closed_form(x, y, th, v, w, sign, dt):
    with jax.enable_x64(True):
        state, control = np.array([x, y, th]), np.array([v, sign * w])
        got = np.asarray(unicycle_step(jnp.array(state), jnp.array(control), dt))
        ref = closed_form(state, control, dt)
        np.testing.assert_allclose(got[:2], ref[:2], atol=1e-11)
        assert angle_diff(got[2], ref[2]) < 1e-12
        assert -np.pi < got[2] <= np.pi


@given(th=st.floats(-np.pi, np.pi), v=finite, w=st.floats(-2.0, 2.0), dt=st.floats(0.01, 2.0))
def test_exact_matches_pytransform3d_screw_exponential(th, v, w, dt):
    """The constant-twist arc is exp of the body twist (omega = (0, 0, w), v = (v, 0, 0)) * dt."""
    with jax.enable_x64(True):
        start = np.array([0.3, -1.2, th])
        got = np.asarray(unicycle_step(jnp.array(start), jnp.array([v, w]), dt))
        t0 = pt.transform_from(
            np.array([[np.cos(th), -np.sin(th), 0], [np.sin(th), np.cos(th), 0], [0, 0, 1]]),
            np.array([start[0], start[1], 0.0]),
        )
        t1 = t0 @ pt.transform_from_exponential_coordinates(np.array([0, 0, w, v, 0, 0]) * dt)
        np.testing.assert_allclose(got[:2], t1[:2, 3], atol=1e-11)
        assert angle_diff(got[2], np.arctan2(t1[1, 0], t1[0, 0])) < 1e-11


def test_exact_matches_rk4_with_tiny_steps():
    with jax.enable_x64(True):
        state = jnp.array([1.0, 2.0, 0.7])
        control = jnp.array([0.4, 0.2])
        n = 200
        fine = rollout(state, jnp.tile(control, (n, 1)), 1.5 / n, step=unicycle_step_rk4)[-1]
        exact = unicycle_step(state, control, 1.5)
        np.testing.assert_allclose(np.asarray(fine), np.asarray(exact), atol=1e-12)
        # One coarse RK4 step is only approximate: a 4th-order error that is measurably nonzero.
        coarse = unicycle_step_rk4(state, jnp.array([0.4, 1.5]), 1.5)
        err = np.abs(
            np.asarray(coarse) - np.asarray(unicycle_step(state, jnp.array([0.4, 1.5]), 1.5))
        )
        assert 1e-6 < err[:2].max() < 1e-1


@given(
    th=st.floats(-np.pi, np.pi),
    v=finite,
    dt=st.floats(0.01, 2.0),
    split=st.floats(0.1, 0.9),
    w=st.floats(-2.0, 2.0),
)
def test_semigroup_property(th, v, dt, split, w):
    """Following the arc for t1 then t2 equals following it for t1 + t2."""
    with jax.enable_x64(True):
        s0, u = jnp.array([0.0, 0.0, th]), jnp.array([v, w])
        two = unicycle_step(unicycle_step(s0, u, split * dt), u, (1 - split) * dt)
        one = unicycle_step(s0, u, dt)
        np.testing.assert_allclose(np.asarray(two[:2]), np.asarray(one[:2]), atol=1e-12)
        assert angle_diff(two[2], one[2]) < 1e-12


def test_w_zero_is_straight_line_and_continuous():
    with jax.enable_x64(True):
        state = jnp.array([0.5, -0.5, 0.9])
        v, dt = 0.4, 0.8
        straight = unicycle_step(state, jnp.array([v, 0.0]), dt)
        expect = np.array([0.5 + v * dt * np.cos(0.9), -0.5 + v * dt * np.sin(0.9), 0.9])
        np.testing.assert_allclose(np.asarray(straight), expect, atol=1e-15)
        # Either side of the series switch (|w dt| = 1e-2) and far from it vs the closed form.
        for w in (1e-2 / dt * (1 - 1e-9), 1e-2 / dt * (1 + 1e-9), 3e-3, -7e-3, 0.1):
            got = np.asarray(unicycle_step(state, jnp.array([v, w]), dt))
            ref = closed_form(np.asarray(state), np.array([v, w]), dt)
            np.testing.assert_allclose(got, ref, atol=1e-14)
        # Tiny w: close to the straight line, deviating by the first-order term v dt^2 w / 2.
        w = 1e-9
        got = np.asarray(unicycle_step(state, jnp.array([v, w]), dt))
        lateral = v * dt * dt * w / 2
        np.testing.assert_allclose(
            got[:2], expect[:2] + lateral * np.array([-np.sin(0.9), np.cos(0.9)]), atol=1e-16
        )


@pytest.mark.parametrize("w", [0.0, 1e-8, 1.25e-2 * (1 - 1e-7), 1.25e-2 * (1 + 1e-7), 0.3, -1.0])
def test_gradient_matches_finite_differences(w):
    dt = 0.8
    weights = jnp.array([0.7, -1.3, 0.4])

    def f(z):
        return jnp.dot(weights, unicycle_step(z[:3], z[3:], dt))

    with jax.enable_x64(True):
        z = jnp.array([0.2, -0.4, 0.6, 0.35, w])
        grad = np.asarray(jax.grad(f)(z))
        assert np.all(np.isfinite(grad))
        h = 1e-6
        fd = np.array([(f(z + h * e) - f(z - h * e)) / (2 * h) for e in np.eye(5)])
        np.testing.assert_allclose(grad, fd, atol=1e-8)


def test_float32_gradient_finite_at_zero_turn():
    g = jax.grad(lambda u: unicycle_step(jnp.zeros(3), u, 0.1).sum())(jnp.array([0.3, 0.0]))
    assert g.dtype == jnp.float32 and np.all(np.isfinite(np.asarray(g)))


def test_jit_vmap_and_broadcasting():
    rng = np.random.default_rng(0)
    states = jnp.asarray(rng.uniform(-2, 2, (6, 3)), dtype=jnp.float32)
    controls = jnp.asarray(rng.uniform(-0.5, 0.5, (6, 2)), dtype=jnp.float32)
    for step in (unicycle_step, unicycle_step_rk4):
        batched = step(states, controls, 0.2)
        mapped = jax.vmap(step, in_axes=(0, 0, None))(states, controls, 0.2)
        jitted = jax.jit(step)(states, controls, 0.2)
        np.testing.assert_allclose(np.asarray(batched), np.asarray(mapped), atol=1e-6)
        np.testing.assert_allclose(np.asarray(batched), np.asarray(jitted), atol=1e-6)
        one = step(states[0], controls[0], 0.2)
        np.testing.assert_allclose(np.asarray(batched[0]), np.asarray(one), atol=1e-6)
    # A single control broadcast against many states, and per-element dt.
    out = unicycle_step(states, controls[0], jnp.full((6,), 0.2))
    assert out.shape == (6, 3)


def test_rollout_shapes_and_values():
    rng = np.random.default_rng(1)
    controls = jnp.asarray(rng.uniform(-0.3, 0.3, (7, 2)), dtype=jnp.float32)
    s0 = jnp.array([1.0, -1.0, 3.0])
    traj = jax.jit(rollout)(s0, controls, 0.25)
    assert traj.shape == (8, 3)
    manual = [s0]
    for u in controls:
        manual.append(unicycle_step(manual[-1], u, 0.25))
    np.testing.assert_allclose(np.asarray(traj), np.asarray(jnp.stack(manual)), atol=1e-6)
    # Leading batch axes: many start states under one sequence, or one start under many.
    batch = rollout(jnp.stack([s0, s0 + 1]), controls, 0.25)
    assert batch.shape == (2, 8, 3)
    np.testing.assert_allclose(np.asarray(batch[0]), np.asarray(traj), atol=1e-6)
    many = rollout(s0, jnp.stack([controls, -controls, controls]), 0.25)
    assert many.shape == (3, 8, 3)
    np.testing.assert_allclose(np.asarray(many[2]), np.asarray(traj), atol=1e-6)
    # Differentiable through the scan.
    g = jax.grad(lambda c: rollout(s0, c, 0.25)[-1, :2].sum())(controls)
    assert g.shape == controls.shape and np.all(np.isfinite(np.asarray(g)))


@given(a=st.floats(-50.0, 50.0))
def test_wrap_angle(a):
    with jax.enable_x64(True):
        got = float(wrap_angle(jnp.array(a)))
        assert -np.pi < got <= np.pi
        assert abs(np.sin(got) - np.sin(a)) < 1e-12 and abs(np.cos(got) - np.cos(a)) < 1e-12


def test_wrap_angle_edges_and_identity():
    assert float(wrap_angle(jnp.float32(-np.pi))) == pytest.approx(np.pi)
    inside = jnp.array([0.1, -3.0, 3.1, 1e-8], dtype=jnp.float32)
    np.testing.assert_array_equal(np.asarray(wrap_angle(inside)), np.asarray(inside))


@given(turn=st.floats(-3.0, 3.0), dist=st.floats(-2.0, 2.0))
@example(turn=1.04e-4, dist=0.85)  # the baselines' arc that once lost its 44 um lateral offset
def test_arc_displacement_float32_matches_float64_closed_form(turn, dist):
    """In float32, (1 - cos a) / a would cancel to 0 for |a| < ~3e-4; the sinc form does not."""
    from jaxwheel.robot.kinematics import arc_displacement

    fwd, lat = arc_displacement(jnp.float32(dist), jnp.float32(turn))
    a = float(np.float32(turn))
    d = float(np.float32(dist))
    # float64 references, with their own series below 1e-8 (never reached by float32 inputs
    # other than 0).
    ref_fwd = d * (np.sin(a) / a if a != 0 else 1.0)
    ref_lat = d * (2 * np.sin(a / 2) ** 2 / a if a != 0 else 0.0)
    np.testing.assert_allclose(float(fwd), ref_fwd, rtol=2e-6, atol=1e-7)
    np.testing.assert_allclose(float(lat), ref_lat, rtol=2e-5, atol=1e-9)
