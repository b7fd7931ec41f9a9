"""Exact collision and clearance of the chair's rectangle against the true occupancy grid.

A collision is the (bare, unpadded) footprint rectangle intersecting the square of an occupied
cell. The test is exact: separating axes of the two convex polygons (the cell's two axes and the
rectangle's two). Clearance is the exact polygon-to-polygon distance, the minimum over vertices of
either polygon to the other one (attained at a vertex for disjoint convex polygons), taken over
the occupied cells of a fixed window around the chair, so one step costs the same on any map.
Cells outside the map count as occupied (the world ends at the map's border).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numba
import numpy as np

from jaxwheel import numba_cache  # noqa: F401  (kernels cached by source tree)
from jaxwheel.maps.grid import OccupancyGrid
from jaxwheel.robot import WheelchairParams


class Rectangle(NamedTuple):
    """The footprint in base_link: x in [x_min, x_max], y in [-half_width, half_width]."""

    x_min: float
    x_max: float
    half_width: float

    @property
    def centre_x(self) -> float:
        return 0.5 * (self.x_min + self.x_max)

    @property
    def half_length(self) -> float:
        return 0.5 * (self.x_max - self.x_min)

    @property
    def circumradius(self) -> float:
        """Distance from the rectangle's centre to a corner."""
        return math.hypot(self.half_length, self.half_width)

    def corners(self) -> np.ndarray:
        """(4, 2) counter-clockwise from rear-right."""
        return np.array(
            [
                [self.x_min, -self.half_width],
                [self.x_max, -self.half_width],
                [self.x_max, self.half_width],
                [self.x_min, self.half_width],
            ]
        )


def chassis_rectangle(robot: WheelchairParams) -> Rectangle:
    """The physical chassis (no padding: padding is the planner's and the MPC's margin)."""
    return Rectangle(robot.footprint_x_min, robot.footprint_x_max, robot.footprint_half_width)


class CollisionGrid(NamedTuple):
    """The true map prepared for window queries: occupancy padded by ``pad`` cells of 'occupied'."""

    occupied: jax.Array  # (H + 2 pad, W + 2 pad) bool
    origin: jax.Array  # (3,)
    resolution: jax.Array  # ()


def collision_grid(grid: OccupancyGrid, half: int, threshold: int = 50) -> CollisionGrid:
    """Pad the map by ``half + 1`` occupied cells (``half`` = :func:`window_cells`)."""
    occ = np.pad(grid.occupied_mask(threshold), half + 1, constant_values=True)
    return CollisionGrid(
        occupied=jnp.asarray(occ),
        origin=jnp.asarray(grid.origin, jnp.float32),
        resolution=jnp.asarray(grid.resolution, jnp.float32),
    )


def window_cells(rect: Rectangle, resolution: float, window_m: float) -> int:
    """Half-size (cells) of the square window that holds every cell within window_m of the chair."""
    return int(math.ceil((rect.circumradius + window_m) / resolution)) + 1


def footprint_clearance(
    cgrid: CollisionGrid, pose: jax.Array, rect: Rectangle, half: int, window_m: float
) -> tuple[jax.Array, jax.Array]:
    """(collides, clearance) of the rectangle at ``pose`` (3,) against the grid.

    ``clearance`` = exact distance from the rectangle to the nearest occupied cell, capped at
    ``window_m``; 0 when colliding. ``half`` (static) is :func:`window_cells`.
    """
    res = cgrid.resolution
    ox, oy, oyaw = cgrid.origin[0], cgrid.origin[1], cgrid.origin[2]
    c0, s0 = jnp.cos(oyaw), jnp.sin(oyaw)
    # Pose in the grid frame (cells axis-aligned there).
    dx, dy = pose[0] - ox, pose[1] - oy
    gx, gy = c0 * dx + s0 * dy, -s0 * dx + c0 * dy
    th = pose[2] - oyaw
    c, s = jnp.cos(th), jnp.sin(th)
    centre = jnp.stack([gx + c * rect.centre_x, gy + s * rect.centre_x])
    size = 2 * half + 1
    # Window of cells around the rectangle's centre; the grid is padded by half + 1 cells.
    col0 = jnp.floor(centre[0] / res).astype(jnp.int32) - half
    row0 = jnp.floor(centre[1] / res).astype(jnp.int32) - half
    pad = half + 1
    occ = jax.lax.dynamic_slice(cgrid.occupied, (row0 + pad, col0 + pad), (size, size))
    rows = (row0 + jnp.arange(size)).astype(jnp.float32)
    cols = (col0 + jnp.arange(size)).astype(jnp.float32)
    cell_c = jnp.stack(jnp.meshgrid((cols + 0.5) * res, (rows + 0.5) * res, indexing="xy"), -1)

    # Rectangle axes and corners in the grid frame.
    ax = jnp.stack([c, s])
    ay = jnp.stack([-s, c])
    hl, hw = rect.half_length, rect.half_width
    signs = jnp.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    corners = centre + signs[:, :1] * hl * ax + signs[:, 1:] * hw * ay  # (4, 2)

    # Separating axis test.
    d = cell_c - centre  # (S, S, 2)
    ext_x = hl * jnp.abs(c) + hw * jnp.abs(s)  # rectangle's half extent along grid x
    ext_y = hl * jnp.abs(s) + hw * jnp.abs(c)
    sep_gx = jnp.abs(d[..., 0]) > ext_x + 0.5 * res
    sep_gy = jnp.abs(d[..., 1]) > ext_y + 0.5 * res
    cell_on_ax = 0.5 * res * (jnp.abs(c) + jnp.abs(s))  # cell's half extent along either rect axis
    sep_ax = jnp.abs(d @ ax) > hl + cell_on_ax
    sep_ay = jnp.abs(d @ ay) > hw + cell_on_ax
    overlap = occ & ~(sep_gx | sep_gy | sep_ax | sep_ay)
    collides = jnp.any(overlap)

    # Squared distances: rectangle corners to cell squares, and cell corners to the rectangle.
    # Cell corners are the (S+1)^2 grid lattice points, each shared by up to four cells.
    gap = jnp.maximum(jnp.abs(corners[None, None] - cell_c[..., None, :]) - 0.5 * res, 0.0)
    d_rc = jnp.min(jnp.sum(gap * gap, -1), -1)  # (S, S)
    lat_x = (col0 + jnp.arange(size + 1)).astype(jnp.float32) * res - centre[0]
    lat_y = (row0 + jnp.arange(size + 1)).astype(jnp.float32) * res - centre[1]
    along = jnp.abs(lat_x[None, :] * c + lat_y[:, None] * s) - hl  # (S+1, S+1)
    across = jnp.abs(-lat_x[None, :] * s + lat_y[:, None] * c) - hw
    lattice = jnp.maximum(along, 0.0) ** 2 + jnp.maximum(across, 0.0) ** 2
    d_cr = jnp.minimum(
        jnp.minimum(lattice[:-1, :-1], lattice[1:, :-1]), jnp.minimum(lattice[:-1, 1:], lattice[1:, 1:])
    )
    dist2 = jnp.where(occ, jnp.minimum(d_rc, d_cr), jnp.inf)
    clearance = jnp.minimum(jnp.sqrt(jnp.min(dist2)), window_m)
    clearance = jnp.where(collides, 0.0, clearance)
    return collides, clearance


@numba.njit(cache=True, nogil=True)
def _clearance_kernel(occupied, pad, gx, gy, th, centre_x, hl, hw, res, half, window_m):
    """:func:`footprint_clearance` for one pose in the grid frame (float64), looping over the
    occupied cells of the window only; a collision returns at once (clearance 0)."""
    c, s = math.cos(th), math.sin(th)
    cx, cy = gx + c * centre_x, gy + s * centre_x
    col0 = int(math.floor(cx / res)) - half
    row0 = int(math.floor(cy / res)) - half
    size = 2 * half + 1
    h, w = occupied.shape
    if not (0 <= row0 + pad and row0 + pad + size <= h and 0 <= col0 + pad
            and col0 + pad + size <= w):
        # Far off the map the window leaves the padded array: every cell there is the outside
        # of the map, which counts as occupied.
        return True, 0.0
    ext_x = hl * abs(c) + hw * abs(s)
    ext_y = hl * abs(s) + hw * abs(c)
    cell_on_ax = 0.5 * res * (abs(c) + abs(s))
    half_cell = 0.5 * res
    corners = np.empty((4, 2))
    for k, (sx, sy) in enumerate(((-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0))):
        corners[k, 0] = cx + sx * hl * c - sy * hw * s
        corners[k, 1] = cy + sx * hl * s + sy * hw * c
    best = math.inf
    for i in range(size):
        r = row0 + i
        for j in range(size):
            col = col0 + j
            if not occupied[r + pad, col + pad]:
                continue
            ccx, ccy = (col + 0.5) * res, (r + 0.5) * res
            dx, dy = ccx - cx, ccy - cy
            separated = (abs(dx) > ext_x + half_cell or abs(dy) > ext_y + half_cell
                         or abs(dx * c + dy * s) > hl + cell_on_ax
                         or abs(-dx * s + dy * c) > hw + cell_on_ax)
            if not separated:
                return True, 0.0
            for k in range(4):  # rectangle corners to the cell's square
                ex = max(abs(corners[k, 0] - ccx) - half_cell, 0.0)
                ey = max(abs(corners[k, 1] - ccy) - half_cell, 0.0)
                best = min(best, ex * ex + ey * ey)
            for lr in (r, r + 1):  # the cell's corners to the rectangle
                for lc in (col, col + 1):
                    lx, ly = lc * res - cx, lr * res - cy
                    along = max(abs(lx * c + ly * s) - hl, 0.0)
                    across = max(abs(-lx * s + ly * c) - hw, 0.0)
                    best = min(best, along * along + across * across)
    return False, min(math.sqrt(best), window_m)


class CollisionChecker:
    """``check(pose) -> (collides, clearance)`` against one true map.

    ``check`` runs the numba kernel (float64; the closed loop calls it every step), equal to
    the JAX :func:`footprint_clearance` (float32) up to rounding (tested); ``check_batch`` the
    JAX function under ``vmap``.
    """

    def __init__(self, grid: OccupancyGrid, robot: WheelchairParams, window_m: float, threshold: int = 50):
        self.rect = chassis_rectangle(robot)
        self.window_m = float(window_m)
        self.half = window_cells(self.rect, float(grid.resolution), self.window_m)
        self.cgrid = collision_grid(grid, self.half, threshold)
        self._fn = _compiled(self.rect, self.half, self.window_m)
        self._occupied = np.asarray(self.cgrid.occupied)
        self._origin = tuple(float(v) for v in grid.origin)
        self._resolution = float(grid.resolution)

    def check(self, pose) -> tuple[bool, float]:
        x, y, th = (float(v) for v in pose)
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
            raise ValueError(f"CollisionChecker.check: pose must be finite, got {(x, y, th)}")
        ox, oy, oyaw = self._origin
        c0, s0 = math.cos(oyaw), math.sin(oyaw)
        dx, dy = x - ox, y - oy
        gx, gy = c0 * dx + s0 * dy, -s0 * dx + c0 * dy
        rect = self.rect
        collides, clearance = _clearance_kernel(self._occupied, self.half + 1, gx, gy, th - oyaw,
                                                rect.centre_x, rect.half_length, rect.half_width,
                                                self._resolution, self.half, self.window_m)
        return bool(collides), float(clearance)

    def check_batch(self, poses) -> tuple[np.ndarray, np.ndarray]:
        collides, clearance = jax.vmap(self._fn, in_axes=(None, 0))(
            self.cgrid, jnp.asarray(poses, jnp.float32)
        )
        return np.asarray(collides), np.asarray(clearance)


_CACHE: dict[tuple, object] = {}


def _compiled(rect: Rectangle, half: int, window_m: float):
    key = (tuple(rect), half, window_m)
    if key not in _CACHE:
        _CACHE[key] = jax.jit(lambda cg, pose: footprint_clearance(cg, pose, rect, half, window_m))
    return _CACHE[key]


def disc_clearance(pose: np.ndarray, rect: Rectangle, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Distance from the rectangle at ``pose`` to discs (P,) (negative = overlap); numpy."""
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    if centres.shape[0] == 0:
        return np.zeros(0)
    c, s = np.cos(pose[2]), np.sin(pose[2])
    rel = centres - np.asarray(pose[:2])
    local = np.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]], -1)
    local[:, 0] -= rect.centre_x
    d = np.maximum(np.abs(local) - np.array([rect.half_length, rect.half_width]), 0.0)
    inside = np.all(np.abs(local) <= np.array([rect.half_length, rect.half_width]), axis=-1)
    dist = np.linalg.norm(d, axis=-1)
    return np.where(inside, -np.asarray(radii, float), dist - np.asarray(radii, float))
