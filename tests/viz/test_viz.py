"""Figures: the drawn artists carry the run's data; files decode; footprint geometry is right."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from PIL import Image

from jaxwheel.maps.grid import OccupancyGrid
from jaxwheel.robot.footprint import footprint_polygon_world
from jaxwheel.robot.params import WheelchairParams
from jaxwheel.viz import (
    animate_episode,
    compare_panels,
    compare_trajectories,
    footprint_polygons,
    grid_image,
    panels_figure,
    plot_episode,
    render_frames,
    run_from_record,
    trajectory_figure,
    video_format,
)
from jaxwheel.viz.maps import WHILL_CORNERS


@given(x=st.floats(-5, 5), y=st.floats(-5, 5), th=st.floats(-4, 4))
def test_footprint_polygons_match_robot_module(x, y, th):
    robot = WheelchairParams()
    ref = np.asarray(footprint_polygon_world(np.array([x, y, th]), robot))
    np.testing.assert_allclose(footprint_polygons(np.array([x, y, th]))[0], ref, atol=1e-5)


def test_whill_corners_are_the_robot_default():
    from jaxwheel.robot.footprint import footprint_corners

    np.testing.assert_allclose(WHILL_CORNERS, footprint_corners(WheelchairParams()))


def test_grid_image_colours():
    grid = OccupancyGrid(np.array([[0, 100], [-1, 50]], np.int8), 0.05)
    img = grid_image(grid)
    assert img[0, 0].tolist() == [1.0, 1.0, 1.0] and img[0, 1].tolist() == [0.0, 0.0, 0.0]
    assert 0.5 < img[1, 0, 0] < 1.0 and img[1, 1, 0] == pytest.approx(0.5)


def _line_with(ax, x):
    return [ln for ln in ax.lines if len(ln.get_xdata()) == len(x)
            and np.allclose(ln.get_xdata(), x)]


def test_trajectory_figure_draws_the_run(record, tmp_path):
    fig = trajectory_figure(record.pose_true, grid=record.true_map, plan=record.plans[-1].poses,
                            predictions=record.prediction, footprint_every=10,
                            start=record.start, goals=record.goals, path=tmp_path / "t.png")
    ax = fig.axes[0]
    assert _line_with(ax, record.pose_true[:, 0])  # executed path
    assert _line_with(ax, record.plans[-1].poses[:, 0])  # A* path
    # Footprints at steps 0, 10, ..., 50 and the last step.
    polys = ax.collections[0].get_paths()
    assert len(polys) == 7
    np.testing.assert_allclose(polys[1].vertices[:4], footprint_polygons(record.pose_true[10])[0])
    img = Image.open(tmp_path / "t.png")
    assert img.size[0] > 400 and img.size[1] > 200


def test_panels_show_orientation_position_velocity(record, tmp_path):
    theta = np.linspace(2.5, 4.0, record.steps)  # crosses pi: wrapped poses jump by -2 pi
    poses = np.c_[record.pose_true[:, :2], np.angle(np.exp(1j * theta))]
    assert np.min(np.diff(poses[:, 2])) < -6.0
    fig = panels_figure(record.t, poses, record.velocity_true, record.command,
                        path=tmp_path / "p.png")
    axes = fig.axes
    assert len(axes) == 5
    np.testing.assert_allclose(axes[0].lines[0].get_ydata(), theta, atol=1e-9)  # continuous
    np.testing.assert_allclose(axes[1].lines[0].get_ydata(), poses[:, 0])
    np.testing.assert_allclose(axes[2].lines[0].get_ydata(), poses[:, 1])
    np.testing.assert_allclose(axes[3].lines[0].get_ydata(), record.velocity_true[:, 0])
    np.testing.assert_allclose(axes[4].lines[0].get_ydata(), record.velocity_true[:, 1])
    assert (tmp_path / "p.png").stat().st_size > 10_000


def test_plot_episode_writes_both_figures(record, tmp_path):
    paths = plot_episode(record, None, tmp_path)
    assert [p.name for p in paths] == ["trajectory.png", "panels.png"]
    for p in paths:
        with Image.open(p) as img:
            img.verify()


def test_animation_frames_follow_the_chair(record, tmp_path):
    frames = render_frames(record.t, record.pose_true, grid=record.true_map, max_frames=12,
                           predictions=record.prediction, goals=record.goals)
    assert len(frames) == 13  # every 5th of 60 steps, plus the last
    assert all(f.shape == frames[0].shape and f.dtype == np.uint8 for f in frames)
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).sum() > 0
    paths = animate_episode(record, None, tmp_path, max_frames=6)
    with Image.open(paths[0]) as gif:
        assert gif.format == "GIF" and gif.n_frames == 7


def test_mp4_falls_back_to_gif_without_ffmpeg(monkeypatch):
    monkeypatch.setattr("shutil.which", lambda name: None)
    assert video_format("mp4") == "gif"
    monkeypatch.setattr("shutil.which", lambda name: "/usr/bin/ffmpeg")
    assert video_format("mp4") == "mp4" and video_format("gif") == "gif"


def test_comparisons_overlay_runs(record, tmp_path):
    other = run_from_record(record, "shifted")
    other["poses"] = record.pose_true + [0.0, 0.3, 0.0]
    runs = [run_from_record(record, "base"), other]
    fig = compare_trajectories(runs, grid=record.true_map, start=record.start,
                               goal=record.goals[0], path=tmp_path / "c.png")
    ax = fig.axes[0]
    assert _line_with(ax, record.pose_true[:, 0]) and len(ax.lines) == 2
    assert [t.get_text() for t in ax.get_legend().get_texts()][:2] == ["base", "shifted"]
    fig = compare_panels(runs, limits=(-0.2, 0.4, -0.2, 0.2), path=tmp_path / "cp.png")
    np.testing.assert_allclose(fig.axes[2].lines[1].get_ydata(), other["poses"][:, 1])


def test_footprint_indices_skip_standing_and_catch_turns():
    from jaxwheel.viz.trajectory import footprint_indices

    still = np.zeros((10, 3))
    turning = np.c_[np.zeros((10, 2)), np.linspace(0.1, 1.0, 10)]
    driving = np.c_[np.linspace(0.1, 3.0, 30), np.zeros(30), np.ones(30)]
    idx = footprint_indices(np.concatenate([still, turning, driving]), 1.0, turn_rad=0.5)
    # first pose, the turn crossing 0.5 rad (index 14), every 1 m of driving, the last pose
    assert idx[0] == 0 and idx[-1] == 49
    assert 14 in idx and not any(1 <= i <= 9 for i in idx)
    xs = np.concatenate([still, turning, driving])[idx[idx >= 20], 0]
    assert np.all(np.diff(xs)[:-1] >= 1.0 - 1e-9)


def test_people_drawn_at_closest_approach(record):
    steps = record.steps
    person = np.c_[np.linspace(4.0, -2.0, steps), np.full(steps, 0.3)][:, None, :]
    fig = trajectory_figure(record.pose_true, grid=record.true_map, people_xy=person,
                            people_radius=np.array([0.3]))
    ax = fig.axes[0]
    k = int(np.argmin(np.hypot(*(person[:, 0] - record.pose_true[:, :2]).T)))
    circles = [p for p in ax.patches if hasattr(p, "get_radius")]
    assert len(circles) == 1
    np.testing.assert_allclose(circles[0].center, person[k, 0])
    assert circles[0].get_radius() == 0.3
