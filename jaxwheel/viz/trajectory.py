"""The trajectory figure: map, planned path, executed path, footprints, via points, start/goal."""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from jaxwheel.maps.grid import OccupancyGrid
from jaxwheel.viz.maps import (
    bounds_of,
    draw_footprints,
    draw_map,
    draw_pose_arrows,
    new_figure,
)


def footprint_indices(poses: np.ndarray, spacing_m: float, turn_rad: float = 0.5) -> np.ndarray:
    """Steps at which the chair moved ``spacing_m`` or turned ``turn_rad`` since the last chosen
    step (the first and last steps always)."""
    poses = np.asarray(poses, float).reshape(-1, 3)
    chosen = [0]
    for k in range(1, len(poses)):
        ref = poses[chosen[-1]]
        moved = np.hypot(*(poses[k, :2] - ref[:2]))
        turned = abs(np.angle(np.exp(1j * (poses[k, 2] - ref[2]))))
        if moved >= spacing_m or turned >= turn_rad:
            chosen.append(k)
    if chosen[-1] != len(poses) - 1:
        chosen.append(len(poses) - 1)
    return np.asarray(chosen)


def draw_trajectory(
    ax: Axes,
    poses: np.ndarray,
    *,
    grid: OccupancyGrid | None = None,
    plan: np.ndarray | None = None,
    plans: Sequence[np.ndarray] = (),
    via_points: np.ndarray | None = None,
    predictions: Sequence[np.ndarray | None] = (),
    footprint: np.ndarray | None = None,
    footprint_every: int = 20,
    footprint_spacing_m: float | None = None,
    start: np.ndarray | None = None,
    goals: np.ndarray | None = None,
    people_xy: np.ndarray | None = None,
    people_radius: np.ndarray | None = None,
    color: str = "tab:blue",
    label: str = "executed",
    crop: tuple[float, float, float, float] | str | None = "auto",
) -> Axes:
    """Draw one run on ``ax``. Arrays: poses (T, 3); plan (M, 3) the final global path (solid);
    plans earlier paths (thin); via_points (V, 3) arrows; predictions per step (N+1, 3) (every
    ``footprint_every``-th drawn thin); goals (G, 3); people_xy (T, P, 2) traces. Footprints are
    drawn every ``footprint_every`` steps, or with ``footprint_spacing_m`` wherever the chair has
    moved that far or turned by 0.5 rad since the last one drawn (no pile-up while it stands)."""
    poses = np.asarray(poses, float).reshape(-1, 3)
    if crop == "auto":
        crop = bounds_of(poses, plan, goals, start, margin=1.0) if len(poses) else None
    if grid is not None:
        draw_map(ax, grid, crop if not isinstance(crop, str) else None)
    for p in plans:
        p = np.asarray(p, float)
        ax.plot(p[:, 0], p[:, 1], color="tab:olive", lw=0.7, alpha=0.5, zorder=2)
    if plan is not None and np.size(plan):
        plan = np.asarray(plan, float)
        ax.plot(plan[:, 0], plan[:, 1], "--", color="tab:green", lw=1.4, label="A* path",
                zorder=2)
    every = max(1, int(footprint_every))
    drawn_pred = False
    for k in range(0, len(predictions), every):
        pred = predictions[k]
        if pred is None:
            continue
        pred = np.asarray(pred, float)
        ax.plot(pred[:, 0], pred[:, 1], color="tab:red", lw=0.7, alpha=0.6, zorder=4,
                label=None if drawn_pred else "MPC prediction")
        drawn_pred = True
    if len(poses):
        if footprint_spacing_m is not None:
            idx = footprint_indices(poses, footprint_spacing_m)
        else:
            idx = np.unique(np.r_[np.arange(0, len(poses), every), len(poses) - 1])
        draw_footprints(ax, poses[idx], footprint, color=color, alpha=0.18)
        ax.plot(poses[:, 0], poses[:, 1], color=color, lw=1.8, label=label, zorder=5)
    if via_points is not None and np.size(via_points):
        draw_pose_arrows(ax, via_points, color="gold", length=0.3, label="via points")
    if people_xy is not None and np.size(people_xy):
        from matplotlib.patches import Circle

        people_xy = np.asarray(people_xy, float)
        radius = (np.full(people_xy.shape[1], 0.25) if people_radius is None
                  else np.asarray(people_radius, float))
        for p in range(people_xy.shape[1]):
            ax.plot(people_xy[:, p, 0], people_xy[:, p, 1], ":", color="tab:purple", lw=1.0,
                    zorder=4, label="people (closest approach)" if p == 0 else None)
            if len(poses) == people_xy.shape[0]:
                # The person and the chair when they were nearest to each other.
                k = int(np.argmin(np.hypot(*(people_xy[:, p] - poses[:, :2]).T)))
                ax.add_patch(Circle(people_xy[k, p], float(radius[p]), fc="tab:purple",
                                    alpha=0.35, zorder=6))
                draw_footprints(ax, poses[k:k + 1], footprint, color="tab:purple", alpha=0.15,
                                zorder=6)
    if start is not None:
        draw_pose_arrows(ax, np.asarray(start)[None], color="tab:orange", length=0.6,
                         label="start", width=0.006)
    if goals is not None and np.size(goals):
        goals = np.asarray(goals, float).reshape(-1, 3)
        draw_pose_arrows(ax, goals, color="tab:red", length=0.6, label="goal", width=0.006)
        for i, g in enumerate(goals):
            if len(goals) > 1:
                ax.annotate(str(i + 1), g[:2], textcoords="offset points", xytext=(4, 4),
                            fontsize=8, color="tab:red", zorder=7)
    return ax


def trajectory_figure(poses: np.ndarray, *, grid: OccupancyGrid | None = None,
                      title: str = "", path: str | os.PathLike | None = None,
                      width: float = 9.0, **kwargs) -> Figure:
    """A figure holding :func:`draw_trajectory`; saved to ``path`` when given."""
    fig = new_figure(width, width * 0.6)
    ax = fig.add_subplot(1, 1, 1)
    draw_trajectory(ax, poses, grid=grid, **kwargs)
    if title:
        ax.set_title(title)
    ax.legend(loc="best", fontsize=7, framealpha=0.8)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path)
    return fig
