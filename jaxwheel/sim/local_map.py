"""Fixed-size local windows of a (large) grid: the MPC's SDF and cheap path-blocked checks.

The MPC is compiled for one SDF shape, so the window always has the same number of cells; cells
beyond the map's border are filled as occupied (the chair must stay on the map).
"""

from __future__ import annotations

import math

import numpy as np

from jaxwheel.maps.grid import OCCUPIED, OccupancyGrid
from jaxwheel.maps.sdf import SignedDistanceField, signed_distance_field


def window_size_cells(window_m: float, resolution: float) -> int:
    return int(math.ceil(window_m / resolution))


def crop_window(grid: OccupancyGrid, centre_xy, size: int, fill: int = OCCUPIED) -> OccupancyGrid:
    """The ``size`` x ``size`` cells of ``grid`` centred on a world point (padded with ``fill``)."""
    geom = grid.geometry
    rc = geom.world_to_cell(np.asarray(centre_xy, dtype=float))
    r0 = int(rc[0]) - size // 2
    c0 = int(rc[1]) - size // 2
    h, w = grid.shape
    out = np.full((size, size), fill, dtype=np.int8)
    rs, re = max(r0, 0), min(r0 + size, h)
    cs, ce = max(c0, 0), min(c0 + size, w)
    if rs < re and cs < ce:
        out[rs - r0 : re - r0, cs - c0 : ce - c0] = grid.data[rs:re, cs:ce]
    ox, oy, yaw = grid.origin
    res = float(grid.resolution)
    c, s = math.cos(yaw), math.sin(yaw)
    gx, gy = c0 * res, r0 * res
    origin = (ox + c * gx - s * gy, oy + s * gx + c * gy, yaw)
    return OccupancyGrid(out, res, origin)


def local_sdf(
    grid: OccupancyGrid, centre_xy, size: int, occupied_threshold: int = 50
) -> tuple[SignedDistanceField, np.ndarray, OccupancyGrid]:
    """SDF of the window (unknown cells count as free, as for the planner); also numpy values."""
    window = crop_window(grid, centre_xy, size)
    sdf = signed_distance_field(window, occupied_threshold=occupied_threshold)
    return sdf, np.asarray(sdf.values), window

