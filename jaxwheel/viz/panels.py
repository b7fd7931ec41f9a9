"""The paper's Fig. 10 / 12 panels: orientation, x, y, v and w over time (one run or several)."""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np
from matplotlib.figure import Figure

from jaxwheel.viz.maps import new_figure

PANEL_LABELS = ("orientation [rad]", "x [m]", "y [m]", "v [m/s]", "w [rad/s]")


def panel_figure(n_panels: int = 5, width: float = 7.0) -> tuple[Figure, list]:
    fig = new_figure(width, 1.6 * n_panels)
    axes = [fig.add_subplot(n_panels, 1, i + 1) for i in range(n_panels)]
    for ax, label in zip(axes, PANEL_LABELS, strict=False):
        ax.set_ylabel(label, fontsize=8)
        ax.grid(True, alpha=0.3)
    for ax in axes[:-1]:
        ax.sharex(axes[-1])
        ax.tick_params(labelbottom=False)
    axes[-1].set_xlabel("t [s]")
    return fig, axes


def draw_panels(axes: Sequence, t: np.ndarray, poses: np.ndarray, velocities: np.ndarray,
                commands: np.ndarray | None = None, *, color: str = "tab:blue",
                label: str | None = None, unwrap: bool = True,
                limits: tuple[float, float, float, float] | None = None) -> None:
    """Plot one run's panels: theta (unwrapped), x, y from poses (T, 3), v and w from
    velocities (T, 2); commands (T, 2) dashed as steps; ``limits`` = (v_min, v_max, w_min, w_max)
    as dotted lines."""
    t = np.asarray(t, float)
    poses = np.asarray(poses, float).reshape(-1, 3)
    vel = np.asarray(velocities, float).reshape(-1, 2)
    theta = np.unwrap(poses[:, 2]) if unwrap else poses[:, 2]
    series = (theta, poses[:, 0], poses[:, 1], vel[:, 0], vel[:, 1])
    for ax, y in zip(axes, series, strict=False):
        ax.plot(t, y, color=color, lw=1.4, label=label)
    if commands is not None:
        cmd = np.asarray(commands, float).reshape(-1, 2)
        for ax, y in zip(axes[3:5], (cmd[:, 0], cmd[:, 1]), strict=False):
            ax.step(t, y, where="post", color=color, lw=0.8, ls="--", alpha=0.7,
                    label=None if label is None else f"{label} (cmd)")
    if limits is not None:
        for ax, (lo, hi) in zip(axes[3:5], (limits[:2], limits[2:]), strict=False):
            for v in (lo, hi):
                ax.axhline(v, color="0.5", lw=0.7, ls=":")


def panels_figure(t: np.ndarray, poses: np.ndarray, velocities: np.ndarray,
                  commands: np.ndarray | None = None, *, title: str = "",
                  path: str | os.PathLike | None = None, **kwargs) -> Figure:
    """Fig.-10-style panels of one run; saved to ``path`` when given."""
    fig, axes = panel_figure()
    draw_panels(axes, t, poses, velocities, commands, **kwargs)
    if title:
        axes[0].set_title(title)
    if kwargs.get("label"):
        axes[0].legend(fontsize=7, loc="best")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path)
    return fig
