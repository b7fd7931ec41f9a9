"""Several runs in one figure (issue 6's paper figures: Fig. 11 trajectories, Fig. 10/12 panels).

A run is a mapping with ``label``, ``t`` (T,), ``poses`` (T, 3), ``velocities`` (T, 2) and optional
``commands`` (T, 2), ``color``; :func:`run_from_record` makes one from an ``EpisodeRecord``.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from jaxwheel.maps.grid import OccupancyGrid
from jaxwheel.viz.maps import bounds_of, draw_map, draw_pose_arrows, new_figure
from jaxwheel.viz.panels import draw_panels, panel_figure

COLORS = ("tab:blue", "goldenrod", "tab:red", "tab:green", "tab:purple", "tab:brown")


def run_from_record(record, label: str | None = None, color: str | None = None
                    ) -> dict[str, Any]:
    run = {"label": label or f"{record.controller} (seed {record.seed})", "t": record.t,
           "poses": record.pose_true, "velocities": record.velocity_true,
           "commands": record.command}
    if color:
        run["color"] = color
    return run


def _color(run: Mapping[str, Any], i: int) -> str:
    return run.get("color") or COLORS[i % len(COLORS)]


def compare_trajectories(runs: Sequence[Mapping[str, Any]], *, grid: OccupancyGrid | None = None,
                         start=None, goal=None, arrow_spacing_m: float = 0.8, title: str = "",
                         path: str | os.PathLike | None = None) -> Figure:
    """Overlay executed paths with heading arrows every ``arrow_spacing_m`` of travel."""
    fig = new_figure(9.0, 5.4)
    ax = fig.add_subplot(1, 1, 1)
    crop = bounds_of(*[r["poses"] for r in runs], start, goal, margin=1.0)
    if grid is not None:
        draw_map(ax, grid, crop)
    for i, run in enumerate(runs):
        poses = np.asarray(run["poses"], float).reshape(-1, 3)
        color = _color(run, i)
        ax.plot(poses[:, 0], poses[:, 1], color=color, lw=1.8, label=run.get("label"), zorder=5)
        s = np.r_[0.0, np.cumsum(np.hypot(*np.diff(poses[:, :2], axis=0).T))]
        marks = np.searchsorted(s, np.arange(0.0, s[-1] + 1e-9, arrow_spacing_m))
        draw_pose_arrows(ax, poses[np.clip(marks, 0, len(poses) - 1)], color=color, length=0.3)
    if start is not None:
        draw_pose_arrows(ax, np.asarray(start, float)[None], color="tab:orange", length=0.6,
                         label="start", width=0.006)
    if goal is not None:
        draw_pose_arrows(ax, np.asarray(goal, float).reshape(-1, 3), color="tab:red", length=0.6,
                         label="goal", width=0.006)
    if title:
        ax.set_title(title)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path)
    return fig


def compare_panels(runs: Sequence[Mapping[str, Any]], *, title: str = "",
                   limits: tuple[float, float, float, float] | None = None,
                   path: str | os.PathLike | None = None) -> Figure:
    """Overlay the orientation/x/y/v/w panels of several runs."""
    fig, axes = panel_figure()
    for i, run in enumerate(runs):
        draw_panels(axes, run["t"], run["poses"], run["velocities"], None, color=_color(run, i),
                    label=run.get("label"), limits=limits if i == 0 else None)
    axes[0].legend(fontsize=7, loc="best")
    if title:
        axes[0].set_title(title)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path)
    return fig
