"""Footprint rectangle, covering circles and the inscribed/circumscribed radii."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from jaxwheel.robot import (
    WheelchairParams,
    circumscribed_radius,
    footprint_circles,
    footprint_corners,
    footprint_polygon_world,
    inscribed_radius,
)


def dense_rectangle(params, n=121):
    x0, x1 = (
        params.footprint_x_min - params.footprint_padding,
        params.footprint_x_max + params.footprint_padding,
    )
    hw = params.footprint_half_width + params.footprint_padding
    gx, gy = np.meshgrid(np.linspace(x0, x1, n), np.linspace(-hw, hw, n))
    return np.stack([gx.ravel(), gy.ravel()], -1)


def test_corners_of_the_whill():
    p = WheelchairParams()
    np.testing.assert_allclose(
        footprint_corners(p),
        [[-0.25, -0.277], [0.735, -0.277], [0.735, 0.277], [-0.25, 0.277]],
    )
    padded = footprint_corners(WheelchairParams(footprint_padding=0.1))
    np.testing.assert_allclose(
        padded, [[-0.35, -0.377], [0.835, -0.377], [0.835, 0.377], [-0.35, 0.377]]
    )
    # Counter-clockwise: positive shoelace area equal to length x width.
    x, y = padded[:, 0], padded[:, 1]
    area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    assert area == pytest.approx(1.185 * 0.754)


@given(
    x_min=st.floats(-1.0, 0.0),
    length=st.floats(0.05, 2.0),
    half_width=st.floats(0.05, 1.0),
    pad=st.floats(0.0, 0.3),
    k=st.integers(1, 8),
)
def test_circles_cover_the_rectangle(x_min, length, half_width, pad, k):
    p = WheelchairParams(
        footprint_x_min=x_min,
        footprint_x_max=x_min + length,
        footprint_half_width=half_width,
        footprint_padding=pad,
        n_footprint_circles=k,
    )
    centres, radius = footprint_circles(p)
    assert centres.shape == (k, 2)
    pts = dense_rectangle(p, n=61)
    nearest = np.min(np.linalg.norm(pts[:, None, :] - centres[None], axis=-1), axis=1)
    assert np.all(nearest <= radius * (1 + 1e-12))
    # Not needlessly large: the corners lie on the covering circles' boundary.
    assert nearest.max() == pytest.approx(radius, rel=1e-9)
    assert radius == pytest.approx(np.hypot(p.length / (2 * k), p.width / 2))


def test_default_circles_overshoot_modestly():
    p = WheelchairParams()
    centres, radius = footprint_circles(p)
    pts = dense_rectangle(p)
    nearest = np.min(np.linalg.norm(pts[:, None, :] - centres[None], axis=-1), axis=1)
    assert np.all(nearest <= radius * (1 + 1e-12))
    # Lateral overshoot beyond the chassis side (documented as 2.6 cm for 4 circles).
    assert radius - p.footprint_half_width == pytest.approx(0.0261, abs=5e-4)


def test_polygon_world_matches_rotation_matrices():
    rng = np.random.default_rng(3)
    p = WheelchairParams(footprint_padding=0.05)
    poses = rng.uniform([-5, -5, -np.pi], [5, 5, np.pi], (9, 3))
    got = np.asarray(jax.jit(lambda q: footprint_polygon_world(q, p))(jnp.asarray(poses)))
    assert got.shape == (9, 4, 2)
    body = footprint_corners(p)
    for pose, world in zip(poses, got, strict=True):
        c, s = np.cos(pose[2]), np.sin(pose[2])
        expect = body @ np.array([[c, s], [-s, c]]) + pose[:2]
        np.testing.assert_allclose(world, expect, atol=1e-5)
    assert footprint_polygon_world(jnp.zeros(3), p).shape == (4, 2)


@pytest.mark.parametrize("pad", [0.0, 0.1])
def test_inscribed_and_circumscribed_against_boundary_samples(pad):
    p = WheelchairParams(footprint_padding=pad)
    corners = footprint_corners(p)
    t = np.linspace(0, 1, 20001)[:, None]
    boundary = np.concatenate(
        [corners[i] + t * (corners[(i + 1) % 4] - corners[i]) for i in range(4)]
    )
    dist = np.linalg.norm(boundary, axis=-1)
    assert inscribed_radius(p) == pytest.approx(dist.min(), abs=1e-6)
    assert circumscribed_radius(p) == pytest.approx(dist.max(), abs=1e-12)
    # The WHILL: the rear edge is nearest (0.25 m), the front corners farthest.
    assert inscribed_radius(p) == pytest.approx(0.25 + pad)
    assert circumscribed_radius(p) == pytest.approx(np.hypot(0.735 + pad, 0.277 + pad))


def test_inscribed_radius_when_the_centre_lies_outside():
    # Rotation centre behind the rectangle: the nearest edge point is the rear edge's midpoint.
    p = WheelchairParams(footprint_x_min=0.2, footprint_x_max=0.8, footprint_half_width=0.3)
    assert inscribed_radius(p) == pytest.approx(0.2)
