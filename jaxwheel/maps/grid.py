"""Grid values that cross module boundaries: occupancy grids and costmaps with their geometry.

Conventions follow ROS (nav_msgs/OccupancyGrid): ``data[row, col]`` with row 0 at the smallest y,
``origin`` = (x, y, yaw) of the lower-left corner of cell (0, 0), ``resolution`` in metres per cell.
Cells are indexed ``(row, col)`` everywhere in jaxwheel; world points are ``(x, y)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

UNKNOWN = -1
FREE = 0
OCCUPIED = 100


@dataclass(frozen=True)
class GridGeometry:
    """Where a 2-D array of cells lies in the world."""

    resolution: float
    origin: tuple[float, float, float]
    shape: tuple[int, int]  # (rows, cols)

    def world_to_cell_float(self, xy: np.ndarray) -> np.ndarray:
        """Continuous (row, col) coordinates of world points; cell (r, c) spans [r, r+1) x [c, c+1)."""
        xy = np.asarray(xy, dtype=float)
        ox, oy, yaw = self.origin
        dx, dy = xy[..., 0] - ox, xy[..., 1] - oy
        c, s = np.cos(yaw), np.sin(yaw)
        gx, gy = c * dx + s * dy, -s * dx + c * dy
        return np.stack([gy / self.resolution, gx / self.resolution], axis=-1)

    def world_to_cell(self, xy: np.ndarray) -> np.ndarray:
        """Integer (row, col) of the cells containing world points (may be out of bounds)."""
        return np.floor(self.world_to_cell_float(xy)).astype(np.int64)

    def cell_to_world(self, rc: np.ndarray) -> np.ndarray:
        """World (x, y) of cell centres."""
        rc = np.asarray(rc, dtype=float)
        gx = (rc[..., 1] + 0.5) * self.resolution
        gy = (rc[..., 0] + 0.5) * self.resolution
        ox, oy, yaw = self.origin
        c, s = np.cos(yaw), np.sin(yaw)
        return np.stack([ox + c * gx - s * gy, oy + s * gx + c * gy], axis=-1)

    def in_bounds(self, rc: np.ndarray) -> np.ndarray:
        rc = np.asarray(rc)
        return (rc[..., 0] >= 0) & (rc[..., 0] < self.shape[0]) & (rc[..., 1] >= 0) & (
            rc[..., 1] < self.shape[1]
        )

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the grid for yaw = 0 (for plotting)."""
        ox, oy, _ = self.origin
        h, w = self.shape
        return (ox, ox + w * self.resolution, oy, oy + h * self.resolution)


class _OnGrid:
    """Geometry shared by every array laid on a grid (needs ``data``, ``resolution``, ``origin``)."""

    @property
    def geometry(self) -> GridGeometry:
        return GridGeometry(float(self.resolution), self.origin, tuple(self.data.shape))

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.data.shape)

    def world_to_cell(self, xy: np.ndarray) -> np.ndarray:
        return self.geometry.world_to_cell(xy)

    def cell_to_world(self, rc: np.ndarray) -> np.ndarray:
        return self.geometry.cell_to_world(rc)


@dataclass(frozen=True)
class OccupancyGrid(_OnGrid):
    """An occupancy grid: int8 data, -1 unknown, 0..100 occupancy probability in percent."""

    data: np.ndarray
    resolution: float
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        data = np.asarray(self.data)
        if data.ndim != 2:
            raise ValueError(f"OccupancyGrid.data must be 2-D, got shape {data.shape}")
        if not np.isfinite(self.resolution) or self.resolution <= 0:
            raise ValueError(f"OccupancyGrid.resolution must be > 0, got {self.resolution}")
        object.__setattr__(self, "data", data.astype(np.int8, copy=False))
        object.__setattr__(self, "origin", tuple(float(v) for v in self.origin))


    def occupied_mask(self, threshold: int = 50, unknown_is_occupied: bool = False) -> np.ndarray:
        """Boolean mask of cells counted as obstacles."""
        occ = self.data >= threshold
        if unknown_is_occupied:
            occ = occ | (self.data < 0)
        return occ


@dataclass(frozen=True)
class Costmap(_OnGrid):
    """A Nav2-style costmap: uint8 data (0 free .. 252, 253 inscribed, 254 lethal, 255 unknown)."""

    data: np.ndarray
    resolution: float
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "data", np.asarray(self.data, dtype=np.uint8))
        object.__setattr__(self, "origin", tuple(float(v) for v in self.origin))



# Nav2 costmap values (nav2_costmap_2d/cost_values.hpp).
FREE_SPACE = 0
MAX_NON_OBSTACLE = 252
INSCRIBED_INFLATED_OBSTACLE = 253
LETHAL_OBSTACLE = 254
NO_INFORMATION = 255
