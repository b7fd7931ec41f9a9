"""Episode animation: GIF through Pillow (always), MP4 through ffmpeg when it is installed."""

from __future__ import annotations

import os
import shutil
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from jaxwheel.maps.grid import OccupancyGrid
from jaxwheel.viz.maps import bounds_of, draw_map, footprint_polygons, new_figure


def video_format(requested: str = "gif") -> str:
    """``mp4`` only if requested and ffmpeg is on PATH (imageio's ffmpeg plugin), else ``gif``."""
    if requested == "mp4" and shutil.which("ffmpeg"):
        return "mp4"
    return "gif"


def render_frames(t: np.ndarray, poses: np.ndarray, *, grid: OccupancyGrid | None = None,
                  predictions: Sequence[np.ndarray | None] = (),
                  plans: Sequence[tuple[float, np.ndarray]] = (), goals: np.ndarray | None = None,
                  people_xy: np.ndarray | None = None, people_radius: np.ndarray | None = None,
                  footprint: np.ndarray | None = None, max_frames: int = 120,
                  width: float = 6.0, dpi: int = 80) -> list[np.ndarray]:
    """RGB frames (H, W, 3) uint8, one every ceil(T / max_frames) steps (the last step included).

    The map is drawn once; each frame moves the footprint, trail, prediction, current plan and
    people.
    """
    from matplotlib.patches import Circle, Polygon

    t = np.asarray(t, float)
    poses = np.asarray(poses, float).reshape(-1, 3)
    n = len(poses)
    stride = max(1, int(np.ceil(n / max(1, max_frames))))
    steps = np.unique(np.r_[np.arange(0, n, stride), n - 1])
    crop = bounds_of(poses, goals, *(p for _, p in plans), margin=1.0)
    aspect = (crop[3] - crop[2]) / max(crop[1] - crop[0], 1e-6)
    fig = new_figure(width, max(2.5, min(width * aspect + 0.6, 2 * width)), dpi)
    ax = fig.add_subplot(1, 1, 1)
    if grid is not None:
        draw_map(ax, grid, crop)
    else:
        ax.set_xlim(crop[0], crop[1])
        ax.set_ylim(crop[2], crop[3])
        ax.set_aspect("equal")
    if goals is not None:
        g = np.asarray(goals, float).reshape(-1, 3)
        ax.quiver(g[:, 0], g[:, 1], 0.6 * np.cos(g[:, 2]), 0.6 * np.sin(g[:, 2]), angles="xy",
                  scale_units="xy", scale=1.0, color="tab:red", width=0.01, zorder=6)
    (trail,) = ax.plot([], [], color="tab:blue", lw=1.5, zorder=5)
    (pred_line,) = ax.plot([], [], color="tab:red", lw=1.0, zorder=5)
    (plan_line,) = ax.plot([], [], "--", color="tab:green", lw=1.2, zorder=3)
    body = Polygon(np.zeros((4, 2)), closed=True, fc="tab:blue", ec="k", alpha=0.5, zorder=6)
    ax.add_patch(body)
    people = []
    if people_xy is not None and np.size(people_xy):
        radii = np.full(people_xy.shape[1], 0.25) if people_radius is None else people_radius
        for r in radii:
            c = Circle((np.nan, np.nan), float(r), fc="tab:purple", alpha=0.5, zorder=6)
            ax.add_patch(c)
            people.append(c)
    title = ax.set_title("")
    fig.tight_layout()
    plan_times = np.array([pt for pt, _ in plans]) if plans else np.zeros(0)
    frames = []
    for k in steps:
        trail.set_data(poses[: k + 1, 0], poses[: k + 1, 1])
        body.set_xy(footprint_polygons(poses[k], footprint)[0])
        pred = predictions[k] if k < len(predictions) else None
        if pred is not None:
            pred_line.set_data(pred[:, 0], pred[:, 1])
        else:
            pred_line.set_data([], [])
        if len(plan_times):
            i = int(np.searchsorted(plan_times, t[k], side="right")) - 1
            if i >= 0:
                plan_line.set_data(plans[i][1][:, 0], plans[i][1][:, 1])
        for p, circle in enumerate(people):
            circle.center = tuple(people_xy[k, p])
        title.set_text(f"t = {t[k]:.1f} s")
        fig.canvas.draw()
        frames.append(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())
    return frames


def write_video(frames: Sequence[np.ndarray], path: str | os.PathLike, fps: float = 10.0
                ) -> Path:
    """Write frames as GIF (Pillow) or MP4 (ffmpeg), chosen by the file suffix."""
    import imageio.v3 as iio

    path = Path(path)
    if path.suffix.lower() == ".mp4":
        iio.imwrite(path, np.stack(frames), fps=fps, codec="libx264")
    else:
        iio.imwrite(path, np.stack(frames), extension=".gif", duration=1000.0 / fps, loop=0)
    return path
