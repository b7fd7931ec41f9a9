"""Dual-quaternion algebra and planar poses, checked against pytransform3d matrices."""

import jax
import jax.numpy as jnp
import numpy as np
import pytransform3d.transformations as pt
from dq_testing import angle_diff, planar_poses, same_transform, spatial_dqs
from hypothesis import given
from hypothesis import strategies as st

from jaxwheel import dq

mul = jax.jit(dq.mul)
inverse = jax.jit(dq.inverse)
normalize = jax.jit(dq.normalize)
transform_point = jax.jit(dq.transform_point)
from_pose = jax.jit(dq.from_pose)
to_pose = jax.jit(dq.to_pose)


def as64(x):
    return jnp.asarray(x, dtype=jnp.float64)


@given(spatial_dqs(), spatial_dqs(), spatial_dqs())
def test_mul_is_associative(a, b, c):
    with jax.enable_x64(True):
        a, b, c = as64(a), as64(b), as64(c)
        left = mul(mul(a, b), c)
        right = mul(a, mul(b, c))
        np.testing.assert_allclose(left, right, atol=1e-12)


@given(spatial_dqs(), spatial_dqs())
def test_mul_composes_like_matrices(a, b):
    with jax.enable_x64(True):
        product = np.asarray(mul(as64(a), as64(b)))
    expected = pt.transform_from_dual_quaternion(a) @ pt.transform_from_dual_quaternion(b)
    np.testing.assert_allclose(pt.transform_from_dual_quaternion(product), expected, atol=1e-10)


@given(spatial_dqs(), st.floats(0.2, 3.0), st.floats(-0.5, 0.5))
def test_inverse_of_unit_and_scaled_dual_quaternions(d, scale, dual_offset):
    with jax.enable_x64(True):
        d = as64(d)
        np.testing.assert_allclose(inverse(d), dq.conj(d), atol=1e-12)
        # A non-unit dual quaternion: scaled, with a dual part not orthogonal to the real part.
        general = scale * d + jnp.concatenate([jnp.zeros(4), dual_offset * d[:4]])
        ident = np.asarray(dq.identity(jnp.float64))
        np.testing.assert_allclose(mul(general, inverse(general)), ident, atol=1e-10)
        np.testing.assert_allclose(mul(inverse(general), general), ident, atol=1e-10)


@given(spatial_dqs(), st.floats(0.2, 3.0), st.floats(-0.5, 0.5))
def test_normalize_restores_unit_conditions(d, scale, dual_offset):
    with jax.enable_x64(True):
        d = as64(d)
        np.testing.assert_allclose(normalize(d), d, atol=1e-12)
        perturbed = scale * d + jnp.concatenate([jnp.zeros(4), dual_offset * d[:4]])
        unit = np.asarray(normalize(perturbed))
    np.testing.assert_allclose(np.sum(unit[:4] ** 2), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.dot(unit[:4], unit[4:]), 0.0, atol=1e-12)
    # The rotation is kept.
    np.testing.assert_allclose(unit[:4], d[:4], atol=1e-12)


@given(spatial_dqs(), st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3))
def test_quat_translation_round_trip_and_transform_point(d, point):
    pq = pt.pq_from_dual_quaternion(d)
    with jax.enable_x64(True):
        rebuilt = dq.from_quat_translation(as64(pq[3:]), as64(pq[:3]))
        np.testing.assert_allclose(rebuilt, d, atol=1e-12)
        np.testing.assert_allclose(dq.rotation(rebuilt), pq[3:], atol=1e-12)
        np.testing.assert_allclose(dq.translation(rebuilt), pq[:3], atol=1e-12)
        moved = np.asarray(transform_point(as64(d), as64(point)))
    expected = pt.transform_from_dual_quaternion(d) @ np.r_[point, 1.0]
    np.testing.assert_allclose(moved, expected[:3], atol=1e-10)


@given(planar_poses())
def test_from_pose_matches_pytransform3d(pose):
    x, y, th = pose
    expected = pt.dual_quaternion_from_pq(np.r_[x, y, 0.0, np.cos(th / 2), 0, 0, np.sin(th / 2)])
    with jax.enable_x64(True):
        np.testing.assert_allclose(from_pose(as64(pose)), expected, atol=1e-12)


@given(planar_poses(), st.integers(-2, 2))
def test_pose_round_trip_wraps_theta(pose, turns):
    shifted = pose + np.array([0.0, 0.0, 2.0 * np.pi * turns])
    back = np.asarray(to_pose(from_pose(jnp.asarray(shifted, dtype=jnp.float32))))
    np.testing.assert_allclose(back[:2], pose[:2], atol=2e-5)
    assert -np.pi < back[2] <= np.pi
    assert abs(angle_diff(back[2], pose[2])) < 2e-5


@given(planar_poses())
def test_antipodal_dual_quaternion_gives_the_same_pose(pose):
    with jax.enable_x64(True):
        d = from_pose(as64(pose))
        p_plus = np.asarray(to_pose(d))
        p_minus = np.asarray(to_pose(-d))
    np.testing.assert_allclose(p_minus[:2], p_plus[:2], atol=1e-12)
    assert abs(angle_diff(p_minus[2], p_plus[2])) < 1e-12
    assert -np.pi < p_minus[2] <= np.pi


def test_theta_pi_is_kept_as_pi():
    with jax.enable_x64(True):
        for d in (from_pose(as64([0.0, 0.0, np.pi])), -from_pose(as64([0.0, 0.0, np.pi]))):
            np.testing.assert_allclose(to_pose(d)[2], np.pi, atol=1e-12)


def test_planar_helpers_broadcast():
    poses = jnp.zeros((4, 5, 3))
    assert from_pose(poses).shape == (4, 5, 8)
    assert to_pose(from_pose(poses)).shape == (4, 5, 3)
    d = from_pose(poses)
    assert mul(d[:1], d).shape == (4, 5, 8)
    assert transform_point(d, jnp.ones(3)).shape == (4, 5, 3)
    assert same_transform(mul(d, dq.conj(d)), np.broadcast_to(dq.identity(), (4, 5, 8)), 1e-6)
