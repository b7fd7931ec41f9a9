"""Figures of one ``jaxwheel.sim.record.EpisodeRecord`` (what ``navigate`` writes)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from jaxwheel.maps.grid import OccupancyGrid
from jaxwheel.viz.animation import render_frames, video_format, write_video
from jaxwheel.viz.panels import panels_figure
from jaxwheel.viz.trajectory import trajectory_figure


def _last_via(record) -> np.ndarray | None:
    for v in reversed(record.via_points or []):
        if v is not None:
            return v
    return None


def plot_episode(record, grid: OccupancyGrid | None = None, out_dir: str | os.PathLike = ".",
                 footprint_spacing_m: float = 0.6, prediction_every_s: float = 2.0,
                 limits: tuple[float, float, float, float] | None = None) -> list[Path]:
    """Write ``trajectory.png`` (map, A* path, executed path, footprints every
    ``footprint_spacing_m`` of travel or 0.5 rad of turning, MPC predictions every
    ``prediction_every_s``, via points, start/goal arrows) and ``panels.png`` (Fig. 10)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    grid = grid if grid is not None else record.true_map
    every = max(1, int(round(prediction_every_s / max(record.dt, 1e-9))))
    plans = [p.poses for p in record.plans]
    title = f"{record.name}: {record.controller}, seed {record.seed}"
    if record.summary is not None:
        title += f" - {record.summary.outcome}"
    traj = out / "trajectory.png"
    trajectory_figure(
        record.pose_true, grid=grid, plan=plans[-1] if plans else None, plans=plans[:-1],
        via_points=_last_via(record), predictions=record.prediction, footprint=record.footprint,
        footprint_every=every, footprint_spacing_m=footprint_spacing_m, start=record.start, goals=record.goals,
        people_xy=record.people_xy, people_radius=record.people_radius, title=title, path=traj)
    panels = out / "panels.png"
    panels_figure(record.t, record.pose_true, record.velocity_true, record.command, title=title,
                  limits=limits, path=panels)
    return [traj, panels]


def animate_episode(record, grid: OccupancyGrid | None = None, out_dir: str | os.PathLike = ".",
                    fmt: str = "gif", fps: float = 10.0, max_frames: int = 120) -> list[Path]:
    """Write ``animation.gif`` (or ``.mp4`` when requested and ffmpeg exists)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    frames = render_frames(
        record.t, record.pose_true, grid=grid if grid is not None else record.true_map,
        predictions=record.prediction, plans=[(p.t, p.poses) for p in record.plans],
        goals=record.goals, people_xy=record.people_xy, people_radius=record.people_radius,
        footprint=record.footprint, max_frames=max_frames)
    path = out / f"animation.{video_format(fmt)}"
    return [write_video(frames, path, fps)]
