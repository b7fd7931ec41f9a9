"""ScLERP vs decoupled interpolation vs the paper's Appendix A formula."""

import jax
import jax.numpy as jnp
import numpy as np
import pytransform3d.transformations as pt
from dq_testing import angle_diff, coord, planar_poses, same_transform, spatial_dqs, unit_interval
from hypothesis import assume, given
from hypothesis import strategies as st

from jaxwheel import dq

sclerp = jax.jit(dq.sclerp)
decoupled = jax.jit(dq.decoupled_interp)
appendix = jax.jit(dq.paper_appendix_interp)
from_pose = jax.jit(dq.from_pose)
to_pose = jax.jit(dq.to_pose)


def as64(x):
    return jnp.asarray(x, dtype=jnp.float64)


TAUS = np.linspace(0.0, 1.0, 5)  # one tau shape for every call: one compilation per function


def planar_via(fn, pose0, pose1, taus=TAUS):
    """Via poses at TAUS, or at a scalar tau (the same compiled program, first row)."""
    scalar = np.ndim(taus) == 0
    taus = np.full(5, taus) if scalar else taus
    with jax.enable_x64(True):
        via = np.asarray(to_pose(fn(from_pose(as64(pose0)), from_pose(as64(pose1)), as64(taus))))
    return via[0] if scalar else via


def test_midpoints_for_the_reference_pose_pair():
    """(0, 0, 0) -> (1, -1, pi/2): the screw turns about a fixed pivot c, (I - R) c = t."""
    pose0, pose1 = np.zeros(3), np.array([1.0, -1.0, np.pi / 2])
    rot = lambda a: np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    pivot = np.linalg.solve(np.eye(2) - rot(np.pi / 2), pose1[:2])
    screw_mid = rot(np.pi / 4) @ (pose0[:2] - pivot) + pivot
    np.testing.assert_allclose(screw_mid, [1 - np.sqrt(0.5), -np.sqrt(0.5)], atol=1e-12)

    sclerp_mid = planar_via(sclerp, pose0, pose1, 0.5)
    decoupled_mid = planar_via(decoupled, pose0, pose1, 0.5)
    np.testing.assert_allclose(sclerp_mid[:2], screw_mid, atol=1e-12)
    np.testing.assert_allclose(decoupled_mid[:2], [0.5, -0.5], atol=1e-12)
    np.testing.assert_allclose(sclerp_mid[2], np.pi / 4, atol=1e-12)
    np.testing.assert_allclose(decoupled_mid[2], np.pi / 4, atol=1e-12)
    gap = np.linalg.norm(sclerp_mid[:2] - decoupled_mid[:2])
    np.testing.assert_allclose(gap, np.sqrt(2.0) * (np.sqrt(0.5) - 0.5), atol=1e-12)  # 0.29 m


@given(spatial_dqs(), spatial_dqs(), unit_interval)
def test_decoupled_matches_pytransform3d_pq_slerp(d0, d1, tau):
    # A relative half turn has two shortest ways; the two libraries may pick different ones.
    assume(abs(np.dot(d0[:4], d1[:4])) > 1e-6)
    pq0, pq1 = pt.pq_from_dual_quaternion(d0), pt.pq_from_dual_quaternion(d1)
    expected = pt.dual_quaternion_from_pq(pt.pq_slerp(pq0, pq1, tau))
    with jax.enable_x64(True):
        got = np.asarray(decoupled(as64(d0), as64(d1), as64(tau)))
    assert same_transform(got, expected, atol=1e-9)


@given(planar_poses(), coord, coord, st.floats(-2.0, 2.0), unit_interval)
def test_decoupled_equals_sclerp_for_pure_rotations_and_translations(pose0, x1, y1, dth, tau):
    same_place = np.array([pose0[0], pose0[1], pose0[2] + dth])
    same_heading = np.array([x1, y1, pose0[2]])
    for pose1 in (same_place, same_heading):
        a = planar_via(decoupled, pose0, pose1, tau)
        b = planar_via(sclerp, pose0, pose1, tau)
        np.testing.assert_allclose(a[:2], b[:2], atol=1e-9)
        np.testing.assert_allclose(angle_diff(a[2], b[2]), 0.0, atol=1e-9)


@given(planar_poses(), planar_poses())
def test_paper_appendix_heading_is_slerp_but_position_ignores_tau(pose0, pose1):
    via = planar_via(appendix, pose0, pose1)
    reference = planar_via(sclerp, pose0, pose1)
    # The real part (heading) is the correct SLERP ...
    np.testing.assert_allclose(angle_diff(via[:, 2], reference[:, 2]), 0.0, atol=1e-9)
    # ... but the position is the same for every tau.
    np.testing.assert_allclose(via[:, :2], np.broadcast_to(via[0, :2], (5, 2)), atol=1e-9)


def test_paper_appendix_misses_both_endpoints_for_the_reference_pair():
    pose0, pose1 = np.zeros(3), np.array([1.0, -1.0, np.pi / 2])
    via = planar_via(appendix, pose0, pose1)
    assert np.linalg.norm(via[0, :2] - pose0[:2]) > 0.5
    assert np.linalg.norm(via[-1, :2] - pose1[:2]) > 0.5


@given(planar_poses(), coord, coord, unit_interval)
def test_paper_appendix_for_a_pure_translation_sits_at_the_midpoint(pose0, x1, y1, tau):
    """With no rotation its dual part is 0.5 q_d,con: half the way, whatever tau is."""
    pose1 = np.array([x1, y1, pose0[2]])
    via = planar_via(appendix, pose0, pose1, tau)
    np.testing.assert_allclose(via[:2], 0.5 * (pose0[:2] + pose1[:2]), atol=1e-9)


def test_interpolations_broadcast_like_sclerp():
    d = jax.ShapeDtypeStruct((5, 8), jnp.float32)
    one = jax.ShapeDtypeStruct((8,), jnp.float32)
    for fn in (dq.decoupled_interp, dq.paper_appendix_interp, dq.sclerp):
        shape = lambda *args: jax.eval_shape(fn, *args).shape  # noqa: B023
        assert shape(one, one, jax.ShapeDtypeStruct((3,), jnp.float32)) == (3, 8)
        assert shape(d, d, jax.ShapeDtypeStruct((3, 1), jnp.float32)) == (3, 5, 8)
        assert shape(d, d, jax.ShapeDtypeStruct((5,), jnp.float32)) == (5, 8)
        assert shape(d, one, 0.5) == (5, 8)
