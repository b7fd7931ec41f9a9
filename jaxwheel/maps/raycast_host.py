"""The simulated LiDAR's exact ray casting on the host, compiled with numba: the simulator's scan.

Same cell model and range conventions as :func:`jaxwheel.maps.lidar.raycast_prepared` (JAX,
float32): a beam stops where it first enters an occupied cell, cells outside the grid are free,
no hit within ``range_max`` reports exactly ``range_max``, a hit closer than ``range_min`` (or a
sensor inside an obstacle) ``range_min``. Each beam first sphere-traces the prepared map's
vertex distance field (every jump a proven lower bound on its hit), then walks its grid-line
crossings in order from one line before where the jumps ended, by the same closed form, and
jumps again whenever a stretch of crossings holds no hit. float64 arithmetic: equal to the JAX
ranges up to float32 rounding, except beams that graze a cell corner (tested).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from jaxwheel import numba_cache  # noqa: F401  (kernels cached by source tree)
from jaxwheel.maps.lidar import prepare_raycast

# Lower bounds lose this much (cells) against rounding; jumps shorter than a cell are not taken.
_MARGIN = 1e-6
_MIN_JUMP = 1.0
# Crossings walked between two tries to jump again.
_STRETCH = 16


def mounted_pose(pose, mount) -> np.ndarray:
    """World (x, y, yaw) of a sensor mounted at ``mount`` (x, y, yaw in the chair's frame) on a
    chair at ``pose`` (host numpy; the composition of jaxwheel.maps.lidar.lidar_pose)."""
    x, y, th = (float(v) for v in pose)
    mx, my, myaw = mount
    c, s = math.cos(th), math.sin(th)
    yaw = math.atan2(math.sin(th + myaw), math.cos(th + myaw))
    return np.array([x + c * mx - s * my, y + s * mx + c * my, yaw])


@numba.njit(cache=True, nogil=True, inline="always")
def _free_radius(vertex_dist, x, y):
    """Lower bound (cells) on the distance from (x, y) to any occupied cell (see lidar.py)."""
    hv, wv = vertex_dist.shape
    x = min(max(x, 0.0), wv - 1.0)
    y = min(max(y, 0.0), hv - 1.0)
    vx, vy = round(x), round(y)
    d = vertex_dist[int(vy), int(vx)] - math.hypot(x - vx, y - vy) - _MARGIN
    return max(d, 0.0)


@numba.njit(cache=True, nogil=True, inline="always")
def _line_before(p, d, t):
    """A line of the family at or just behind the point at distance t: the walk starts there.
    (The first line ahead is floor(q) + 1 going up, ceil(q) - 1 going down: one line of
    slack, as re-entering a free cell is harmless where missing a crossing is not.)"""
    q = p + t * d
    return math.floor(q) if d >= 0.0 else math.ceil(q)


@numba.njit(cache=True, nogil=True)
def _cast(occ, vertex_dist, px, py, dirs, t_limit):
    h, w = occ.shape
    n = dirs.shape[0]
    out = np.full(n, np.inf)
    r0, c0 = int(math.floor(py)), int(math.floor(px))
    if 0 <= r0 < h and 0 <= c0 < w and occ[r0, c0]:
        out[:] = 0.0
        return out
    for b in range(n):
        dx, dy = dirs[b, 0], dirs[b, 1]
        # Where the ray leaves the grid box (slab method): nothing to hit beyond.
        limit = t_limit
        if dx > 0.0:
            limit = min(limit, (w - px) / dx)
        elif dx < 0.0:
            limit = min(limit, -px / dx)
        if dy > 0.0:
            limit = min(limit, (h - py) / dy)
        elif dy < 0.0:
            limit = min(limit, -py / dy)
        if limit < 0.0:
            continue
        inv_x = 1.0 / dx if dx != 0.0 else math.inf
        inv_y = 1.0 / dy if dy != 0.0 else math.inf
        step_x = 1.0 if dx >= 0.0 else -1.0
        step_y = 1.0 if dy >= 0.0 else -1.0
        t = 0.0
        jumped = True
        while jumped:
            jumped = False
            while True:  # sphere trace
                r = _free_radius(vertex_dist, px + t * dx, py + t * dy)
                if r < _MIN_JUMP or t > limit:
                    break
                t += r
            if t > limit:
                break
            # The lines crossed next: x = kx (vertical family) and y = ky (horizontal).
            kx = _line_before(px, dx, t)
            ky = _line_before(py, dy, t)
            walked = 0
            while True:
                tx = (kx - px) * inv_x if dx != 0.0 else math.inf
                ty = (ky - py) * inv_y if dy != 0.0 else math.inf
                if tx <= ty:
                    tc = tx
                    col = int(kx) if dx >= 0.0 else int(kx) - 1
                    b_at = py + tx * dy
                    row = int(math.floor(b_at)) if dy >= 0.0 else int(math.ceil(b_at)) - 1
                    kx += step_x
                else:
                    tc = ty
                    row = int(ky) if dy >= 0.0 else int(ky) - 1
                    b_at = px + ty * dx
                    col = int(math.floor(b_at)) if dx >= 0.0 else int(math.ceil(b_at)) - 1
                    ky += step_y
                if tc > limit:
                    break
                if tc >= 0.0 and 0 <= row < h and 0 <= col < w and occ[row, col]:
                    out[b] = tc
                    break
                walked += 1
                if walked >= _STRETCH and _free_radius(vertex_dist, px + tc * dx,
                                                       py + tc * dy) >= _MIN_JUMP:
                    t = tc
                    jumped = True
                    break
    return out


class HostRaycaster:
    """``HostRaycaster(grid_occ, resolution)`` prepares a static map once; ``cast(origin,
    sensor_pose, angles, range_min, range_max)`` returns float32 ranges (B,) as
    :func:`jaxwheel.maps.lidar.raycast_prepared` does."""

    def __init__(self, grid_occ, resolution: float) -> None:
        rmap = prepare_raycast(grid_occ, resolution)
        self.occ = np.asarray(rmap.occ).astype(bool)
        self.vertex_dist = np.asarray(rmap.vertex_dist, np.float64)
        self.resolution = float(resolution)

    def cast(self, origin, sensor_pose, angles, range_min: float, range_max: float) -> np.ndarray:
        x, y, theta = (float(v) for v in sensor_pose)
        ox, oy, oyaw = (float(v) for v in origin)
        res = self.resolution
        c, s = math.cos(oyaw), math.sin(oyaw)
        px = (c * (x - ox) + s * (y - oy)) / res
        py = (-s * (x - ox) + c * (y - oy)) / res
        phi = theta - oyaw + np.asarray(angles, np.float64)
        dirs = np.stack([np.cos(phi), np.sin(phi)], axis=-1)
        t_hit = _cast(self.occ, self.vertex_dist, px, py, dirs, float(range_max) / res)
        r = t_hit * res
        r = np.where(r > range_max, range_max, r)
        return np.maximum(r, range_min).astype(np.float32)
