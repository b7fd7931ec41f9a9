"""Footprint geometry: the exact rectangle (collision checks) and covering circles (smooth costs).

All shapes are in base_link (origin at the rotation centre) and include ``footprint_padding``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxwheel.robot.params import WheelchairParams


def _bounds(params: WheelchairParams) -> tuple[float, float, float]:
    pad = params.footprint_padding
    return (
        params.footprint_x_min - pad,
        params.footprint_x_max + pad,
        params.footprint_half_width + pad,
    )


def footprint_corners(params: WheelchairParams) -> np.ndarray:
    """(4, 2) corners of the padded rectangle, counter-clockwise from rear-right."""
    x0, x1, hw = _bounds(params)
    return np.array([[x0, -hw], [x1, -hw], [x1, hw], [x0, hw]], dtype=float)


def footprint_rectangle(params: WheelchairParams) -> tuple[float, float, float]:
    """``(x_min, x_max, half_width)`` of the padded rectangle in base_link."""
    return _bounds(params)


def footprint_boundary(params: WheelchairParams, n_points: int) -> np.ndarray:
    """(P, 2) points on the padded rectangle's boundary, counter-clockwise from the rear-right
    corner: every corner is a point, and each edge gets a share of the ``n_points`` (at least
    one segment) proportional to its length, equally spaced. P = ``n_points`` up to rounding
    (at least 4); the largest spacing is :func:`boundary_spacing`."""
    corners = footprint_corners(params)
    points = []
    for a, b, n in zip(corners, np.roll(corners, -1, axis=0), _edge_segments(params, n_points),
                       strict=True):
        t = np.arange(n)[:, None] / n
        points.append(a + t * (b - a))
    return np.concatenate(points)


def _edge_segments(params: WheelchairParams, n_points: int) -> list[int]:
    x0, x1, hw = _bounds(params)
    lengths = np.array([x1 - x0, 2 * hw, x1 - x0, 2 * hw])
    return [max(1, int(round(n_points * le / lengths.sum()))) for le in lengths]


def boundary_spacing(params: WheelchairParams, n_points: int) -> float:
    """Largest distance (m) between neighbouring points of :func:`footprint_boundary`."""
    x0, x1, hw = _bounds(params)
    lengths = [x1 - x0, 2 * hw, x1 - x0, 2 * hw]
    return float(max(le / n for le, n in zip(lengths, _edge_segments(params, n_points),
                                             strict=True)))


def footprint_circles(params: WheelchairParams) -> tuple[np.ndarray, float]:
    """K equal circles on the x axis whose union covers the padded rectangle.

    The rectangle is cut into K equal slabs along x; each circle sits at a slab's centre with the
    slab's half-diagonal as radius, sqrt((L / 2K)^2 + (W / 2)^2). Returns (centres (K, 2), radius).
    """
    x0, x1, hw = _bounds(params)
    k = params.n_footprint_circles
    slab = (x1 - x0) / k
    centres = np.stack([x0 + (np.arange(k) + 0.5) * slab, np.zeros(k)], axis=-1)
    return centres, float(np.hypot(0.5 * slab, hw))


def footprint_polygon_world(pose: jax.Array, params: WheelchairParams) -> jax.Array:
    """Corners in the world of the footprint at poses (..., 3) -> (..., 4, 2)."""
    pose = jnp.asarray(pose)
    corners = jnp.asarray(footprint_corners(params), dtype=jnp.result_type(pose, jnp.float32))
    c, s = jnp.cos(pose[..., 2])[..., None], jnp.sin(pose[..., 2])[..., None]
    cx, cy = corners[:, 0], corners[:, 1]
    return jnp.stack([pose[..., 0:1] + c * cx - s * cy, pose[..., 1:2] + s * cx + c * cy], axis=-1)


def _distance_to_segment(a: np.ndarray, b: np.ndarray) -> float:
    """Distance from the origin to the segment ab."""
    ab = b - a
    t = np.clip(-np.dot(a, ab) / np.dot(ab, ab), 0.0, 1.0)
    return float(np.linalg.norm(a + t * ab))


def inscribed_radius(params: WheelchairParams) -> float:
    """Smallest distance from the rotation centre to a footprint edge (Nav2's inscribed radius)."""
    corners = footprint_corners(params)
    return min(_distance_to_segment(corners[i], corners[(i + 1) % 4]) for i in range(len(corners)))


def circumscribed_radius(params: WheelchairParams) -> float:
    """Largest distance from the rotation centre to a footprint corner (Nav2's circumscribed)."""
    return float(np.max(np.linalg.norm(footprint_corners(params), axis=-1)))
