"""Clearance-keeping string pulling (jaxwheel.planning.string_pull): property-wise on random
obstacle fields, the shortened path stays passable and keeps the clearance it promises; and
plan() with it on keeps that clearance after smoothing and resampling."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy import ndimage

from jaxwheel.maps.grid import Costmap
from jaxwheel.planning import NoPathError, PlannerConfig, astar, plan, traversal_costs
from jaxwheel.planning.config import PathSmoothingConfig
from jaxwheel.planning.string_pull import (
    clearance_cells,
    pull_open_stretches,
    segment_clearance,
    string_pull,
)

RES = 0.05
STEP = 0.25  # planner.smoothing.check_step_cells
FLOORS = st.sampled_from([0.0, 2.0, 4.0, math.inf])  # cells


def nav2_costs(wall: np.ndarray) -> np.ndarray:
    """Nav2-like costs from a wall mask: 254 wall, 253 within 0.15 m, decaying to 0 at 0.5 m."""
    dist = ndimage.distance_transform_edt(~wall) * RES
    data = np.where(dist <= 0.5, 252 * np.exp(-5.0 * (dist - 0.15)), 0.0)
    data = np.where(dist <= 0.15, 253, np.floor(np.minimum(data, 252)))
    data[wall] = 254
    return data.astype(np.uint8)


@st.composite
def worlds(draw):
    """A 40 x 40 cell room with 1-6 random boxes, and a free start and goal cell."""
    wall = np.zeros((40, 40), dtype=bool)
    wall[[0, -1], :] = wall[:, [0, -1]] = True
    for _ in range(draw(st.integers(1, 6))):
        r, c = draw(st.integers(2, 34)), draw(st.integers(2, 34))
        wall[r:r + draw(st.integers(1, 8)), c:c + draw(st.integers(1, 8))] = True
    data = nav2_costs(wall)
    free = np.argwhere(data < 253)
    if len(free) < 2:
        return None
    a, b = draw(st.integers(0, len(free) - 1)), draw(st.integers(0, len(free) - 1))
    return data, tuple(free[a]), tuple(free[b])


def raw_polyline(traversal, start, goal):
    cells, _ = astar(traversal, start, goal)
    return cells + 0.5


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(world=worlds(), floor=FLOORS)
def test_pulled_segments_are_passable_and_keep_the_stretch_clearance(world, floor):
    if world is None:
        return
    data, start, goal = world
    traversal = traversal_costs(data, PlannerConfig())
    try:
        raw = raw_polyline(traversal, start, goal)
    except NoPathError:
        return
    out = string_pull(traversal, raw, STEP, 100.0, floor)
    index = [int(np.flatnonzero((raw == p).all(axis=1))[0]) for p in out]
    assert index[0] == 0 and index[-1] == len(raw) - 1
    assert index == sorted(index)  # a subsequence of the input, in order
    clearance = clearance_cells(traversal)
    for i, j in zip(index[:-1], index[1:], strict=True):
        direct = segment_clearance(clearance, raw[i], raw[j], STEP)
        stretch = min(segment_clearance(clearance, raw[k], raw[k + 1], STEP, skip_blocked=True)
                      for k in range(i, j))
        assert direct > 0  # passable: touches no impassable cell
        if j > i + 1:
            assert direct >= min(stretch, floor)


def path_clearance(costmap, clearance, poses, step):
    grid_xy = costmap.geometry.world_to_cell_float(poses[:, :2])
    return min(segment_clearance(clearance, a, b, step)
               for a, b in zip(grid_xy[:-1], grid_xy[1:], strict=True))


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(world=worlds(), floor_m=st.sampled_from([0.0, 0.1, 0.2, math.inf]))
def test_planned_path_keeps_the_clearance(world, floor_m):
    """plan()'s final poses (smoothed, pulled, resampled) avoid impassable cells and keep
    min(floor, the unpulled plan's smallest clearance) less one cell (resampled chords cut the
    pulled corners by less than that)."""
    if world is None:
        return
    data, start, goal = world
    costmap = Costmap(data, RES, (0.0, 0.0, 0.0))
    pulled = PlannerConfig(smoothing=PathSmoothingConfig(string_pull=True,
                                                         string_pull_clearance_m=floor_m))
    pose = [[*costmap.cell_to_world(np.array(c, float)), 0.0] for c in (start, goal)]
    try:
        plain = plan(costmap, *pose, PlannerConfig())
    except NoPathError:
        return
    path = plan(costmap, *pose, pulled)
    clearance = clearance_cells(traversal_costs(data, pulled))
    if len(plain.poses) < 2:
        return
    keep = min(floor_m / RES, path_clearance(costmap, clearance, plain.poses, STEP))
    assert path_clearance(costmap, clearance, path.poses, STEP) >= keep - 1.0
    np.testing.assert_allclose(path.poses[[0, -1]], plain.poses[[0, -1]])
    assert path.length <= plain.length + 1e-9


def test_manoeuvres_are_kept_and_reindexed():
    """pull_open_stretches leaves a manoeuvre's poses as they were and moves its span to where
    they now are; the open stretches around it are pulled (shorter than the zigzag)."""
    costmap = Costmap(np.zeros((40, 80), dtype=np.uint8), RES, (0.0, 0.0, 0.0))
    cfg = PlannerConfig(smoothing=PathSmoothingConfig(string_pull=True))
    x = np.arange(0.0, 3.5, 0.05)
    zigzag = 0.5 + 0.1 * (np.floor(x / 0.5) % 2)  # a staircase 0.1 m high
    poses = np.stack([x, zigzag, np.zeros_like(x)], axis=1)
    spans = ((30, 40),)
    poses[30:41, 2] = 0.3  # "manoeuvre" headings, not tangents
    out, new_spans = pull_open_stretches(costmap.geometry, traversal_costs(costmap.data, cfg),
                                         poses, spans, cfg)
    (a, b), = new_spans
    np.testing.assert_array_equal(out[a:b + 1], poses[30:41])
    def length(p):
        return float(np.sum(np.hypot(*np.diff(p[:, :2], axis=0).T)))

    assert length(out[:a + 1]) < length(poses[:31]) - 0.1
    assert length(out[b:]) < length(poses[40:]) - 0.1
    np.testing.assert_array_equal(out[[0, -1]], poses[[0, -1]])


def test_a_staircase_becomes_one_segment():
    """Open floor: octile A* goes diagonal then straight (or a staircase of both); pulled, it is
    the straight line, where the cost-aware shortcut (valley costs) keeps the corner."""
    data = np.zeros((30, 60), dtype=np.uint8)
    traversal = traversal_costs(data, PlannerConfig())
    raw = raw_polyline(traversal, (3, 3), (20, 55))
    assert len(raw) > 2
    out = string_pull(traversal, raw, STEP, 100.0, math.inf)
    np.testing.assert_array_equal(out, raw[[0, -1]])


def test_a_segment_is_refused_where_it_would_come_closer_than_the_stretch():
    """A wall's corner: the pulled path may not cut closer to it than the A* path did (floor
    inf), and may come within the floor when the floor is lower."""
    wall = np.zeros((40, 40), dtype=bool)
    wall[:, [0, -1]] = wall[[0, -1], :] = True
    wall[0:22, 18:21] = True  # a wall from the bottom; the way goes over its top
    data = nav2_costs(wall)
    traversal = traversal_costs(data, PlannerConfig())
    raw = raw_polyline(traversal, (5, 8), (5, 32))
    clearance = clearance_cells(traversal)
    ends = np.floor(raw).astype(int)
    astar_clearance = clearance[ends[:, 0], ends[:, 1]].min()
    for floor in (math.inf, 1.0):
        out = string_pull(traversal, raw, STEP, 100.0, floor)
        pulled = min(segment_clearance(clearance, a, b, STEP) for a, b in zip(out[:-1], out[1:], strict=True))
        assert pulled >= min(astar_clearance, floor)
        assert len(out) < len(raw)
    assert pulled < astar_clearance  # the low floor let it hug the corner more


def test_config_rejects_negative_clearance():
    from jaxwheel.errors import ConfigError

    with pytest.raises(ConfigError, match="string_pull_clearance_m"):
        PathSmoothingConfig(string_pull_clearance_m=-0.1)
