"""Signed distance field for the MPC: metres to the nearest obstacle, differentiable in JAX.

Built once per map update with an exact Euclidean distance transform (outside jit: numba,
equal to scipy's); queried inside jit by bilinear interpolation of the values at cell centres.
Positive in free space, negative inside obstacles. Outside the grid the field is clamped to its
border values (the MPC's local-map state bounds keep predictions inside anyway).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxwheel.maps.grid import OccupancyGrid


class SignedDistanceField(NamedTuple):
    """A pytree: ``values`` (H, W) metres at cell centres; ``origin`` (3,) and ``resolution`` ()."""

    values: jnp.ndarray
    origin: jnp.ndarray
    resolution: jnp.ndarray


def signed_distance_field(
    grid: OccupancyGrid,
    occupied_threshold: int = 50,
    unknown_is_obstacle: bool = False,
    dtype=np.float32,
) -> SignedDistanceField:
    """Exact signed Euclidean distance (metres) from each cell centre to the nearest obstacle cell.

    Distances are between cell centres minus half a cell, so a cell next to an obstacle has
    distance ~0.5 * resolution (the obstacle's edge), and obstacle cells are negative.
    """
    # (imported here: the controller needs only the field type, and numba's import is slow)
    from jaxwheel.maps.costmap import signed_distance

    occ = grid.occupied_mask(occupied_threshold, unknown_is_occupied=unknown_is_obstacle)
    res = float(grid.resolution)
    if not occ.any():
        big = res * float(sum(occ.shape))
        values = np.full(occ.shape, big, dtype=dtype)
    elif occ.all():
        values = np.full(occ.shape, -0.5 * res, dtype=dtype)
    else:
        values = signed_distance(occ, res).astype(dtype, copy=False)
    dtype = jax.dtypes.canonicalize_dtype(dtype)
    values, origin, resolution = _on_device(
        np.asarray(values, dtype), np.asarray(grid.origin, dtype), np.asarray(res, dtype))
    return SignedDistanceField(values=values, origin=origin, resolution=resolution)


@jax.jit
def _on_device(*arrays):
    # jit's dispatch moves numpy inputs to the device in ~22 us for a 120 x 120 field plus
    # two small arrays; jax.device_put of the same tuple takes ~98 us (measured).
    return arrays


def to_device(a, dtype) -> jax.Array:
    """``jnp.asarray(a, dtype)`` without an eager XLA op: jax arrays (and tracers) of that dtype
    pass through, host data is cast by numpy and transferred (per SDF rebuild in the closed loop
    three ``jnp.asarray`` took ~0.14 ms, measured)."""
    dtype = jax.dtypes.canonicalize_dtype(dtype)
    if isinstance(a, jax.Array):
        return a if a.dtype == dtype else a.astype(dtype)
    return _on_device(np.asarray(a, dtype))[0]


def sdf_lookup(values: np.ndarray, window, xy: np.ndarray) -> np.ndarray:
    """Nearest-cell SDF values (of ``window``, an OccupancyGrid) at world points (numpy); points
    outside it get +inf."""
    rc = window.geometry.world_to_cell(np.asarray(xy, dtype=float))
    inside = window.geometry.in_bounds(rc)
    out = np.full(rc.shape[:-1], np.inf)
    if np.any(inside):
        out[inside] = values[rc[inside, 0], rc[inside, 1]]
    return out


def sdf_query(sdf: SignedDistanceField, points: jnp.ndarray) -> jnp.ndarray:
    """Signed distance (metres) at world points (..., 2), bilinear and differentiable; pure JAX."""
    ox, oy, yaw = sdf.origin[0], sdf.origin[1], sdf.origin[2]
    dx, dy = points[..., 0] - ox, points[..., 1] - oy
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    gx, gy = c * dx + s * dy, -s * dx + c * dy
    h, w = sdf.values.shape
    # Continuous index with cell centres at integers.
    fc = jnp.clip(gx / sdf.resolution - 0.5, 0.0, w - 1.0)
    fr = jnp.clip(gy / sdf.resolution - 0.5, 0.0, h - 1.0)
    r0 = jnp.clip(jnp.floor(fr), 0, max(h - 2, 0)).astype(jnp.int32)
    c0 = jnp.clip(jnp.floor(fc), 0, max(w - 2, 0)).astype(jnp.int32)
    r1 = jnp.minimum(r0 + 1, h - 1)
    c1 = jnp.minimum(c0 + 1, w - 1)
    tr = fr - r0
    tc = fc - c0
    v = sdf.values
    v00, v01, v10, v11 = v[r0, c0], v[r0, c1], v[r1, c0], v[r1, c1]
    top = v00 * (1 - tc) + v01 * tc
    bot = v10 * (1 - tc) + v11 * tc
    return top * (1 - tr) + bot * tr
