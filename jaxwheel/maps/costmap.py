"""Nav2-style inflated costmaps from occupancy grids, on an exact Euclidean distance transform.

Costs follow nav2_costmap_2d's InflationLayer::computeCost, with ``d`` the distance in cells
between cell centres to the nearest obstacle cell (Nav2 caches ``hypot(dx, dy)`` per offset):

- ``d == 0`` (an obstacle cell): 254 (LETHAL_OBSTACLE)
- ``d * resolution <= inscribed_radius``: 253 (INSCRIBED_INFLATED_OBSTACLE)
- else, for ``d <= ceil(inflation_radius / resolution)`` (Nav2's cellDistance cut-off):
  ``uint8(252 * exp(-cost_scaling_factor * (d * resolution - inscribed_radius)))`` (truncated,
  as Nav2's cast truncates)
- beyond: 0 (FREE_SPACE).

Nav2 propagates obstacle sources breadth-first, which can pick a slightly farther source than
the nearest one; we use the exact nearest obstacle, which is what Nav2's propagation aims at.

The distance transform is Felzenszwalb & Huttenlocher's exact separable squared-EDT, compiled
with numba (scipy's ``distance_transform_edt`` gives the same distances but takes ~250 ms on a
2000 x 2000 map here; this takes a fraction of that), and the cost is a table lookup on the
integer squared distance, so the whole inflation is two linear passes over the grid.
"""

from __future__ import annotations

import math
import numbers

import numba
import numpy as np

from jaxwheel import numba_cache  # noqa: F401  (kernels cached by source tree)
from jaxwheel.maps.config import CostmapConfig
from jaxwheel.maps.grid import (
    FREE_SPACE,
    INSCRIBED_INFLATED_OBSTACLE,
    LETHAL_OBSTACLE,
    MAX_NON_OBSTACLE,
    NO_INFORMATION,
    Costmap,
    OccupancyGrid,
)

# Squared distances saturate here (cells^2); far beyond any inflation radius we use.
_FAR = np.int64(2**62)


@numba.njit(cache=True, nogil=True)
def _column_distances(mask: np.ndarray, cap: int) -> np.ndarray:
    """Distance (cells) along each column to the nearest True cell, saturated at ``cap``.

    Two sweeps, each a loop over rows of contiguous columns (cache friendly in C order).
    """
    h, w = mask.shape
    g = np.empty((h, w), dtype=np.int32)
    for c in range(w):
        g[0, c] = 0 if mask[0, c] else cap
    for r in range(1, h):
        for c in range(w):
            g[r, c] = 0 if mask[r, c] else min(g[r - 1, c] + 1, cap)
    for r in range(h - 2, -1, -1):
        for c in range(w):
            if g[r + 1, c] + 1 < g[r, c]:
                g[r, c] = g[r + 1, c] + 1
    return g


@numba.njit(cache=True, nogil=True, inline="always")
def _row_envelope(g_row, cap, f, v, z, out_row, far) -> None:
    """Squared distances along one row from column distances: lower envelope of parabolas.

    Felzenszwalb & Huttenlocher (2012). Columns whose distance reached ``cap`` carry no
    parabola: any distance through them is >= cap, so results below cap stay exact and the
    rest are >= cap (``far`` when the row has no parabola at all).
    """
    w = g_row.shape[0]
    k = -1
    for q in range(w):
        gq = g_row[q]
        if gq >= cap:
            continue
        f[q] = gq * gq
        if k < 0:
            k = 0
            v[0] = q
            z[0] = -np.inf
            z[1] = np.inf
            continue
        # z[0] = -inf stops the pop loop at the first parabola.
        while True:
            p = v[k]
            s = ((f[q] + q * q) - (f[p] + p * p)) / (2.0 * (q - p))
            if s > z[k]:
                break
            k -= 1
        k += 1
        v[k] = q
        z[k] = s
        z[k + 1] = np.inf
    if k < 0:
        for c in range(w):
            out_row[c] = far
        return
    k = 0
    for c in range(w):
        while z[k + 1] < c:
            k += 1
        d = c - v[k]
        out_row[c] = d * d + f[v[k]]


@numba.njit(cache=True, nogil=True)
def _squared_edt(mask: np.ndarray) -> np.ndarray:
    """Exact squared Euclidean distance (cells^2) to the nearest True cell; _FAR if none."""
    h, w = mask.shape
    cap = h + w + 1  # more than any in-grid column distance
    g = _column_distances(mask, cap)
    out = np.empty((h, w), dtype=np.int64)
    f = np.empty(w, dtype=np.int64)
    v = np.empty(w, dtype=np.int64)
    z = np.empty(w + 1, dtype=np.float64)
    for r in range(h):
        _row_envelope(g[r], cap, f, v, z, out[r], _FAR)
    return out


@numba.njit(cache=True, nogil=True)
def _signed_distance(occupied: np.ndarray, resolution: float) -> np.ndarray:
    """Cell-centre distance to the nearest obstacle cell minus half a cell (float32 metres),
    negative inside obstacles (the distance to the nearest free cell); both sets non-empty."""
    outside = _squared_edt(occupied)
    inside = _squared_edt(~occupied)
    h, w = occupied.shape
    out = np.empty((h, w), dtype=np.float32)
    half = 0.5 * resolution
    for r in range(h):
        for c in range(w):
            if occupied[r, c]:
                out[r, c] = -(np.sqrt(np.float64(inside[r, c])) * resolution - half)
            else:
                out[r, c] = np.sqrt(np.float64(outside[r, c])) * resolution - half
    return out


def signed_distance(occupied: np.ndarray, resolution: float) -> np.ndarray:
    """Signed distance (float32 metres) of each cell centre to the nearest obstacle's edge.

    Free cells: the exact Euclidean distance between cell centres to the nearest True cell
    minus half a cell; True cells: minus (the distance to the nearest free cell minus half a
    cell). Equals the same built from ``scipy.ndimage.distance_transform_edt`` (tested), ~4x
    faster on the MPC's 120 x 120 windows. Needs at least one True and one False cell.
    """
    occupied = np.ascontiguousarray(np.asarray(occupied, dtype=bool))
    if occupied.ndim != 2 or not occupied.any() or occupied.all():
        raise ValueError("signed_distance: needs a 2-D mask with both obstacle and free cells, "
                         f"got shape {occupied.shape}")
    return _signed_distance(occupied, float(resolution))


@numba.njit(cache=True, nogil=True)
def _inflate(
    obstacles: np.ndarray, unknown: np.ndarray, table: np.ndarray, cutoff: int, keep_unknown: bool
) -> np.ndarray:
    """Costs by table lookup on squared distances, exact up to ``cutoff`` cells, fused by row."""
    h, w = obstacles.shape
    cap = cutoff + 1
    g = _column_distances(obstacles, cap)
    n = table.shape[0]
    out = np.empty((h, w), dtype=np.uint8)
    d2 = np.empty(w, dtype=np.int64)
    f = np.empty(w, dtype=np.int64)
    v = np.empty(w, dtype=np.int64)
    z = np.empty(w + 1, dtype=np.float64)
    for r in range(h):
        _row_envelope(g[r], cap, f, v, z, d2, _FAR)
        for c in range(w):
            e = d2[c]
            cost = table[e] if e < n else np.uint8(0)
            # Nav2 (inflate_unknown = false): unknown stays unknown unless inscribed or lethal.
            if keep_unknown and unknown[r, c] and cost < 253:
                cost = np.uint8(255)
            out[r, c] = cost
    return out


def distance_transform(mask: np.ndarray, resolution: float = 1.0) -> np.ndarray:
    """Exact Euclidean distance (metres) from each cell centre to the nearest True cell centre.

    Equals ``scipy.ndimage.distance_transform_edt(~mask) * resolution``; float64. Cells of the
    mask are 0. With no True cell at all every distance is ``inf``.
    """
    mask = np.ascontiguousarray(np.asarray(mask, dtype=bool))
    if mask.ndim != 2:
        raise ValueError(f"distance_transform: mask must be 2-D, got shape {mask.shape}")
    d2 = _squared_edt(mask)
    out = np.sqrt(d2.astype(np.float64)) * float(resolution)
    out[d2 >= _FAR] = np.inf
    return out


def cost_table(
    resolution: float, inscribed_radius: float, inflation_radius: float, cost_scaling_factor: float
) -> np.ndarray:
    """Nav2 cost (uint8) for each integer squared cell distance 0..cutoff^2 (index = d^2)."""
    cutoff = max(0, math.ceil(inflation_radius / resolution))  # Nav2's cellDistance
    # Inscribed cells must be covered even if the inflation radius is smaller.
    cutoff = max(cutoff, math.ceil(inscribed_radius / resolution))
    d = np.sqrt(np.arange(cutoff * cutoff + 1, dtype=np.float64))
    metres = d * resolution
    factor = np.exp(-cost_scaling_factor * (metres - inscribed_radius))
    decayed = np.floor(MAX_NON_OBSTACLE * np.minimum(factor, 1.0))
    table = np.where(metres <= inscribed_radius, INSCRIBED_INFLATED_OBSTACLE, decayed)
    table[0] = LETHAL_OBSTACLE
    # Squared distances that are not sums of two squares never occur; harmless entries.
    return table.astype(np.uint8)


def _inscribed_radius_of(robot) -> float:
    if isinstance(robot, numbers.Real):
        return float(robot)
    from jaxwheel.robot.footprint import inscribed_radius

    return float(inscribed_radius(robot))


def inflate_costmap(grid: OccupancyGrid, robot, cfg: CostmapConfig | None = None) -> Costmap:
    """Inflate an occupancy grid into a Nav2 costmap (see the module docstring for the values).

    ``robot``: the inscribed radius in metres, or a WheelchairParams (its footprint's inscribed
    radius is used). Obstacles are cells with occupancy >= ``cfg.lethal_threshold``; unknown
    cells (-1) are free, lethal or 255 according to ``cfg.unknown_policy``.
    """
    cfg = CostmapConfig() if cfg is None else cfg
    inscribed = _inscribed_radius_of(robot)
    if not (math.isfinite(inscribed) and inscribed >= 0):
        raise ValueError(f"inflate_costmap: inscribed radius must be >= 0 m, got {inscribed}")
    data = grid.data
    unknown = data < 0
    obstacles = data >= cfg.lethal_threshold
    if cfg.unknown_policy == "lethal":
        obstacles = obstacles | unknown
    table = cost_table(
        float(grid.resolution), inscribed, cfg.inflation_radius, cfg.cost_scaling_factor
    )
    cutoff = math.isqrt(table.shape[0] - 1)
    costs = _inflate(
        np.ascontiguousarray(obstacles),
        np.ascontiguousarray(unknown),
        table,
        cutoff,
        cfg.unknown_policy == "unknown",
    )
    return Costmap(costs, grid.resolution, grid.origin)


__all__ = [
    "FREE_SPACE",
    "NO_INFORMATION",
    "cost_table",
    "distance_transform",
    "inflate_costmap",
]
