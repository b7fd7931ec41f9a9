"""log/exp, screw power and ScLERP: properties, the unicycle arc, and pytransform3d agreement."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import pytransform3d.transformations as pt
from dq_testing import (
    angle_diff,
    coord,
    planar_poses,
    random_spatial_dqs,
    same_transform,
    spatial_dqs,
    unit_interval,
)
from hypothesis import assume, given
from hypothesis import strategies as st

from jaxwheel import dq

log = jax.jit(dq.log)
exp = jax.jit(dq.exp)
power = jax.jit(dq.power)
sclerp = jax.jit(dq.sclerp)
from_pose = jax.jit(dq.from_pose)
to_pose = jax.jit(dq.to_pose)

IDENTITY = np.eye(1, 8)[0]


def as64(x):
    return jnp.asarray(x, dtype=jnp.float64)


def canonical(d):
    """The representative of +-d whose real scalar part is >= 0."""
    d = np.asarray(d, dtype=float)
    return d * np.where(d[..., :1] < 0, -1.0, 1.0)


def unit_residuals(d):
    d = np.asarray(d, dtype=float)
    return np.sum(d[..., :4] ** 2, axis=-1) - 1.0, np.sum(d[..., :4] * d[..., 4:], axis=-1)


@given(spatial_dqs())
def test_exp_of_log_is_the_canonical_input(d):
    assume(abs(d[0]) > 1e-12)  # a half turn exactly: log(d) and log(-d) are the two valid answers
    with jax.enable_x64(True):
        back = np.asarray(exp(log(as64(d))))
        np.testing.assert_allclose(np.asarray(log(as64(-d))), np.asarray(log(as64(d))), atol=1e-12)
    np.testing.assert_allclose(back, canonical(d), atol=1e-10)


@given(
    st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3),
    st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=3),
)
def test_log_of_exp_round_trip(a, b):
    xi = np.r_[a, b]
    assume(np.linalg.norm(a) < 1.5)  # half angle < pi/2 keeps the rotation below pi
    with jax.enable_x64(True):
        np.testing.assert_allclose(log(exp(as64(xi))), xi, atol=1e-10)


def test_log_of_pure_translation_and_identity():
    t = np.array([0.3, -1.2, 2.0])
    d_trans = pt.dual_quaternion_from_pq(np.r_[t, 1.0, 0.0, 0.0, 0.0])
    with jax.enable_x64(True):
        np.testing.assert_allclose(log(as64(d_trans)), np.r_[0, 0, 0, 0.5 * t], atol=1e-15)
        np.testing.assert_allclose(log(as64(IDENTITY)), np.zeros(6), atol=0)
        np.testing.assert_allclose(exp(as64(np.zeros(6))), IDENTITY, atol=0)


@given(spatial_dqs())
def test_power_one_and_zero(d):
    with jax.enable_x64(True):
        np.testing.assert_allclose(power(as64(d), 1.0), canonical(d), atol=1e-10)
        np.testing.assert_allclose(power(as64(d), 0.0), IDENTITY, atol=1e-12)


@given(spatial_dqs(), st.floats(-0.7, 0.7), st.floats(-0.7, 0.7))
def test_power_adds_exponents(d, s, t):
    with jax.enable_x64(True):
        d = as64(d)
        np.testing.assert_allclose(dq.mul(power(d, s), power(d, t)), power(d, s + t), atol=1e-9)


@given(spatial_dqs(), spatial_dqs(), st.lists(unit_interval, min_size=4, max_size=4))
def test_sclerp_endpoints_and_unit_norm(d0, d1, taus):
    taus = np.r_[0.0, taus, 1.0]
    out = np.asarray(sclerp(jnp.asarray(d0, jnp.float32), jnp.asarray(d1, jnp.float32), taus))
    assert out.shape == (6, 8)
    norm_res, ortho_res = unit_residuals(out)
    np.testing.assert_allclose(norm_res, 0.0, atol=2e-6)
    np.testing.assert_allclose(ortho_res, 0.0, atol=2e-5)
    np.testing.assert_allclose(out[0], d0, atol=2e-5)
    assert same_transform(out[-1], d1, atol=2e-5)


def unicycle_arc(pose0, v, w, t):
    """Exact unicycle motion with constant (v, w) for time t (w != 0)."""
    x0, y0, th0 = pose0
    th = th0 + w * t
    return np.stack(
        [x0 + v / w * (np.sin(th) - np.sin(th0)), y0 - v / w * (np.cos(th) - np.cos(th0)), th],
        axis=-1,
    )


@given(
    planar_poses(),
    st.floats(-0.4, 0.4),
    st.floats(0.02, 0.3) | st.floats(-0.3, -0.02),
    st.floats(0.5, 10.0),
)
def test_sclerp_follows_the_unicycle_arc(pose0, v, w, duration):
    assume(abs(w * duration) < 0.95 * np.pi)  # the arc is then the shortest screw
    taus = np.linspace(0.0, 1.0, 9)
    expected = unicycle_arc(pose0, v, w, taus * duration)
    pose1 = expected[-1]
    with jax.enable_x64(True):
        via = np.asarray(to_pose(sclerp(from_pose(as64(pose0)), from_pose(as64(pose1)), taus)))
    np.testing.assert_allclose(via[:, :2], expected[:, :2], atol=1e-9)
    np.testing.assert_allclose(angle_diff(via[:, 2], expected[:, 2]), 0.0, atol=1e-9)


@given(planar_poses(), coord, coord, st.floats(0.05, 3.0))
def test_sclerp_takes_the_short_way_for_antipodal_inputs(pose0, x1, y1, turn):
    """A heading change across +-pi: -d1 gives the same via poses, and turns by < pi."""
    # Relative turn pi - turn/2: the end heading usually wraps across +-pi.
    pose1 = np.array([x1, y1, pose0[2] + np.pi - 0.5 * turn])
    taus = np.linspace(0.0, 1.0, 9)
    with jax.enable_x64(True):
        d0, d1 = from_pose(as64(pose0)), from_pose(as64(pose1))
        via = np.asarray(to_pose(sclerp(d0, d1, taus)))
        via_neg = np.asarray(to_pose(sclerp(d0, -d1, taus)))
        via_neg0 = np.asarray(to_pose(sclerp(-d0, d1, taus)))
    for other in (via_neg, via_neg0):
        np.testing.assert_allclose(other[:, :2], via[:, :2], atol=1e-9)
        np.testing.assert_allclose(angle_diff(other[:, 2], via[:, 2]), 0.0, atol=1e-9)
    # Heading moves monotonically by the short way, total |change| = pi - turn/2 < pi.
    steps = angle_diff(via[1:, 2], via[:-1, 2])
    np.testing.assert_allclose(steps, (np.pi - 0.5 * turn) / 8, atol=1e-9)


def test_sclerp_broadcasts_tau_against_leading_axes():
    rng = np.random.default_rng(3)
    d0 = jnp.asarray(random_spatial_dqs(rng, 5), jnp.float32)
    d1 = jnp.asarray(random_spatial_dqs(rng, 5), jnp.float32)
    taus = jnp.asarray([0.1, 0.5, 0.9], jnp.float32)
    grid = np.asarray(sclerp(d0, d1, taus[:, None]))  # (3, 1) against (5,): (3, 5, 8)
    assert grid.shape == (3, 5, 8)
    per_pair = np.asarray(sclerp(d0, d1, taus[np.arange(5) % 3]))  # one tau per pair
    assert per_pair.shape == (5, 8)
    for i in range(5):
        along = np.asarray(sclerp(d0[i], d1[i], taus))  # (8,) with (3,): (3, 8)
        assert along.shape == (3, 8)
        np.testing.assert_allclose(grid[:, i], along, atol=1e-6)
        np.testing.assert_allclose(per_pair[i], along[i % 3], atol=1e-6)
    assert jax.eval_shape(dq.power, d0, taus[:, None]).shape == (3, 5, 8)


# Reference: pytransform3d's screw-parameter implementation (no sign flip in its sclerp, so the
# reference is given the end pose with the sign that makes D0* D1 have a scalar part >= 0).
def pytransform3d_sclerp(d0, d1, tau):
    rel = pt.concatenate_dual_quaternions(pt.dq_q_conj(d0), d1)
    d1 = d1 if rel[0] >= 0 else -d1
    return pt.dual_quaternion_sclerp(d0, d1, tau)


@pytest.fixture(scope="module")
def random_pairs():
    rng = np.random.default_rng(20261212)
    n = 64
    return (
        random_spatial_dqs(rng, n),
        random_spatial_dqs(rng, n),
        rng.uniform(0.0, 1.0, size=n),
        rng.uniform(-0.5, 1.5, size=n),
    )


@pytest.mark.parametrize("dtype,atol", [("float64", 1e-10), ("float32", 1e-5)])
def test_agrees_with_pytransform3d(random_pairs, dtype, atol):
    d0, d1, tau, exponent = random_pairs
    expected_sclerp = np.stack(
        [pytransform3d_sclerp(a, b, t) for a, b, t in zip(d0, d1, tau, strict=False)]
    )
    powered_in = canonical(d0)
    expected_power = np.stack(
        [pt.dual_quaternion_power(d, e) for d, e in zip(powered_in, exponent, strict=False)]
    )
    with jax.enable_x64(dtype == "float64"):
        cast = lambda x: jnp.asarray(x, dtype=dtype)
        got_sclerp = np.asarray(sclerp(cast(d0), cast(d1), cast(tau)))
        got_power = np.asarray(power(cast(powered_in), cast(exponent)))
    assert got_sclerp.dtype == np.dtype(dtype)
    np.testing.assert_allclose(got_sclerp, expected_sclerp, atol=atol)
    np.testing.assert_allclose(got_power, expected_power, atol=atol)
