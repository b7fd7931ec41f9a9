"""Drawing an occupancy grid and the chair's footprint on matplotlib axes (no pyplot state)."""

from __future__ import annotations

import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure

from jaxwheel.maps.grid import OccupancyGrid

# Default WHILL rectangle in base_link (x in [-0.25, 0.735], y in [-0.277, 0.277]), CCW.
WHILL_CORNERS = np.array([[-0.25, -0.277], [0.735, -0.277], [0.735, 0.277], [-0.25, 0.277]])
UNKNOWN_GREY = 0.82


def new_figure(width: float = 8.0, height: float = 5.0, dpi: int = 110) -> Figure:
    """A figure with an Agg canvas attached, independent of pyplot's global state."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = Figure(figsize=(width, height), dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def grid_image(grid: OccupancyGrid) -> np.ndarray:
    """RGB image (H, W, 3) in grid row order: free white, occupied black, unknown light grey."""
    data = grid.data.astype(float)
    shade = np.where(data < 0, UNKNOWN_GREY, 1.0 - np.clip(data, 0, 100) / 100.0)
    return np.repeat(shade[..., None], 3, axis=-1)


def draw_map(ax: Axes, grid: OccupancyGrid, crop: tuple[float, float, float, float] | None = None
             ) -> None:
    """Show ``grid`` with world coordinates on the axes (yaw of the origin ignored)."""
    ax.imshow(grid_image(grid), origin="lower", extent=grid.geometry.extent,
              interpolation="nearest", zorder=0)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if crop is not None:
        ax.set_xlim(crop[0], crop[1])
        ax.set_ylim(crop[2], crop[3])


def footprint_polygons(poses: np.ndarray, corners: np.ndarray | None = None) -> np.ndarray:
    """World corners (K, 4, 2) of the footprint at poses (K, 3)."""
    poses = np.asarray(poses, float).reshape(-1, 3)
    corners = WHILL_CORNERS if corners is None else np.asarray(corners, float)
    c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
    x = poses[:, 0:1] + c * corners[None, :, 0] - s * corners[None, :, 1]
    y = poses[:, 1:2] + s * corners[None, :, 0] + c * corners[None, :, 1]
    return np.stack([x, y], axis=-1)


def draw_footprints(ax: Axes, poses: np.ndarray, corners: np.ndarray | None = None,
                    color: str = "tab:green", alpha: float = 0.25, zorder: int = 3
                    ) -> PolyCollection:
    coll = PolyCollection(footprint_polygons(poses, corners), facecolors=color, edgecolors=color,
                          alpha=alpha, linewidths=0.8, zorder=zorder)
    ax.add_collection(coll)
    return coll


def draw_pose_arrows(ax: Axes, poses: np.ndarray, color: str = "k", length: float = 0.4,
                     zorder: int = 6, label: str | None = None, width: float = 0.004) -> None:
    """Heading arrows (quiver) at poses (K, 3)."""
    poses = np.asarray(poses, float).reshape(-1, 3)
    if poses.shape[0] == 0:
        return
    ax.quiver(poses[:, 0], poses[:, 1], length * np.cos(poses[:, 2]),
              length * np.sin(poses[:, 2]), angles="xy", scale_units="xy", scale=1.0,
              color=color, width=width, headwidth=3.5, headlength=4.0, headaxislength=3.5,
              zorder=zorder, label=label)


def bounds_of(*point_sets: np.ndarray, margin: float = 1.0) -> tuple[float, float, float, float]:
    """(x_min, x_max, y_min, y_max) around all given (.., 2+) point arrays plus a margin."""
    pts = [np.asarray(p, float).reshape(-1, np.shape(p)[-1])[:, :2] for p in point_sets
           if p is not None and np.size(p)]
    allp = np.concatenate(pts, axis=0)
    allp = allp[np.all(np.isfinite(allp), axis=1)]
    lo, hi = allp.min(axis=0) - margin, allp.max(axis=0) + margin
    return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])
