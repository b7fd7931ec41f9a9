"""Exact clearance of the footprint rectangle to the occupied cells of an :class:`ObstacleField`.

The signed distance field says where the obstacles are: its obstacle cells are exactly the cells
with a negative value (:func:`jaxwheel.maps.sdf.signed_distance_field`). This module measures
the distance from the rectangle to those cells' squares exactly, the same geometry as the
simulator's collision rule (:mod:`jaxwheel.sim.collision`), for the few poses the safety layer
checks per solve. (The SDF read at points alone is off by up to ~2 cm next to a cell's corner
at 5 cm cells: its values are distances between cell centres minus half a cell, and bilinear
interpolation rounds the cone around a corner; see :func:`jaxwheel.control.cost.footprint_clearance`.)

For two disjoint convex polygons the distance is attained at a vertex of one of them, so per
cell it is the smallest of the 4 rectangle corners' distances to the square and the 4 square
corners' distances to the rectangle, each a closed form (``|max(|p| - half, 0)|`` in the box's
own frame). It is 0 exactly when they overlap, provided neither shape can cross the other
without holding one of its corners, which holds whenever the rectangle's width and length
exceed the cell's diagonal (a 0.55 m chair, 5 cm cells).

Cells are searched in a square window of ``2 half + 1`` cells around the cell holding the
rectangle's centre: every cell closer than ``(half - 0.5) res - R`` to the rectangle (R: the
rectangle's half-diagonal) is in it. Beyond that distance (the window's reach) and when the
footprint overlaps a cell (then the value is the SDF-sampled one, negative inside obstacles,
so "do not get worse" still compares penetrations), the SDF-sampled clearance is used.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp


def window_reach(half: int, resolution, half_diagonal: float):
    """Distance (m) from the rectangle within which every cell is in the window."""
    return (half - 0.5) * resolution - half_diagonal


def _window(field, poses, centre_x: float, half: int):
    """Each pose's window: (occupied (B, S, S) bool, offsets (m, grid axes) of the window's
    column centres (B, S) and row centres (B, S) from the rectangle's centre).

    One ``dynamic_slice`` per pose (a block gather); at the grid's border the window is moved
    inwards (it still holds every in-grid cell of the unmoved window: those beyond are outside
    the grid, which counts as free; the SDF-sampled clearance covers the border)."""
    size = 2 * half + 1
    values = field.values
    h, w = values.shape
    if h < size or w < size:  # (static) a field smaller than the window: pad it with free cells
        values = jnp.pad(values, ((0, max(size - h, 0)), (0, max(size - w, 0))),
                         constant_values=1.0)
    ox, oy, yaw = field.origin[0], field.origin[1], field.origin[2]
    c, s = jnp.cos(poses[:, 2]), jnp.sin(poses[:, 2])
    dx = poses[:, 0] + c * centre_x - ox
    dy = poses[:, 1] + s * centre_x - oy
    cy, sy = jnp.cos(yaw), jnp.sin(yaw)
    gc = (cy * dx + sy * dy) / field.resolution - 0.5  # centres at integer indices
    gr = (-sy * dx + cy * dy) / field.resolution - 0.5
    hv, wv = values.shape
    c0 = jnp.clip(jnp.round(gc) - half, 0, wv - size).astype(jnp.int32)
    r0 = jnp.clip(jnp.round(gr) - half, 0, hv - size).astype(jnp.int32)
    block = jax.vmap(lambda r, cc: jax.lax.dynamic_slice(values, (r, cc), (size, size)))(r0, c0)
    k = jnp.arange(size, dtype=gc.dtype)
    ddx = (c0[:, None].astype(gc.dtype) + k - gc[:, None]) * field.resolution
    ddy = (r0[:, None].astype(gc.dtype) + k - gr[:, None]) * field.resolution
    in_grid = ((r0[:, None] + jnp.arange(size) < h)[:, :, None]
               & (c0[:, None] + jnp.arange(size) < w)[:, None, :])
    return (block < 0) & in_grid, ddx, ddy


def _hinge2(x, half):
    e = jnp.maximum(jnp.abs(x) - half, 0.0)
    return e * e


def _cells_distance2(ddx, ddy, heading, half_length, half_width, half_cell):
    """(B, S, S) squared distance from the rectangle (centre at the origin, ``heading`` (B,) in
    grid axes) to each window cell's square (centre offsets ddx (B, S) columns, ddy rows).

    Written so that most work is per row or per column, not per cell: a square's distance to a
    point splits into a column part plus a row part, and a cell centre's coordinates in the
    rectangle's frame are a column part plus a row part (measured 2x faster than per cell)."""
    c, s = jnp.cos(heading)[:, None, None], jnp.sin(heading)[:, None, None]
    x, y = ddx[:, None, :], ddy[:, :, None]  # (B, 1, S) columns, (B, S, 1) rows
    best = None
    for sx, sy in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
        # the rectangle's corner (sx hl, sy hw), in grid axes, against the axis-aligned square
        kx = c * (sx * half_length) - s * (sy * half_width)
        ky = s * (sx * half_length) + c * (sy * half_width)
        d_corner = _hinge2(x - kx, half_cell) + _hinge2(y - ky, half_cell)
        # the square's corner (sx h, sy h), in the rectangle's frame, against the rectangle
        qx, qy = x + sx * half_cell, y + sy * half_cell
        bx = c * qx + s * qy
        by = c * qy - s * qx
        d_square = _hinge2(bx, half_length) + _hinge2(by, half_width)
        d = jnp.minimum(d_corner, d_square)
        best = d if best is None else jnp.minimum(best, d)
    return best


def rectangle_clearance(field, poses: jax.Array, rect: tuple[float, float, float], half: int,
                        sampled: jax.Array) -> jax.Array:
    """Clearance (m) of the rectangle ``rect`` = (x_min, x_max, half_width) (base_link) at poses
    (..., 3) to the field's obstacle cells, exact within the window's reach
    (:func:`window_reach`); ``sampled`` (...) is the SDF-sampled clearance used beyond it and
    inside obstacles (see the module docstring). ``half`` (static): the window's half-size."""
    x_min, x_max, half_width = rect
    half_length = 0.5 * (x_max - x_min)
    shape = poses.shape[:-1]
    flat = poses.reshape(-1, 3)
    occupied, ddx, ddy = _window(field, flat, 0.5 * (x_min + x_max), half)
    heading = flat[:, 2] - field.origin[2]
    d2 = _cells_distance2(ddx, ddy, heading, half_length, half_width, 0.5 * field.resolution)
    d2 = jnp.where(occupied, d2, jnp.inf)
    nearest2 = jnp.min(d2, axis=(-2, -1)).reshape(shape).astype(sampled.dtype)
    exact = jnp.sqrt(jnp.maximum(nearest2, 1e-12))  # (floored: a finite gradient at contact)
    reach = window_reach(half, field.resolution, math.hypot(half_length, half_width))
    return jnp.where(nearest2 <= 0.0, jnp.minimum(sampled, 0.0),
                     jnp.where(exact < reach, exact, jnp.maximum(sampled, reach)))
