"""plan() on a synthetic Nav2 costmap: collision-free, uniform spacing, goal heading, policies."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from scipy import ndimage

from jaxwheel.config import CONFIG_DIR, register_configs, to_object
from jaxwheel.errors import ConfigError
from jaxwheel.maps.grid import Costmap
from jaxwheel.planning import NoPathError, PlannerConfig, astar, plan, traversal_costs
from jaxwheel.planning.path import resample, wrap_angle

RES = 0.05
ORIGIN = (-1.0, 2.0, 0.0)


@pytest.fixture(scope="module")
def costmap() -> Costmap:
    """4 m x 3 m room: border walls, an inner wall with a 0.8 m door, a pillar; Nav2-like costs
    built here from scipy's EDT (254 wall, 253 within 0.2 m, decaying to 0 at 0.6 m)."""
    rows, cols = 60, 80
    wall = np.zeros((rows, cols), dtype=bool)
    wall[[0, -1], :] = True
    wall[:, [0, -1]] = True
    wall[:, 40:42] = True
    wall[24:40, 40:42] = False  # the door
    wall[10:16, 60:66] = True  # a pillar
    dist = ndimage.distance_transform_edt(~wall) * RES
    data = np.where(dist <= 0.6, 252 * np.exp(-5.0 * (dist - 0.2)), 0.0)
    data = np.where(dist <= 0.2, 253, np.floor(np.minimum(data, 252)))
    data[wall] = 254
    return Costmap(data.astype(np.uint8), RES, ORIGIN)


def world(costmap: Costmap, row: float, col: float) -> np.ndarray:
    return costmap.cell_to_world(np.array([row, col]))


def dense_cells(costmap: Costmap, poses: np.ndarray) -> np.ndarray:
    """Cells under the poses and under samples every 0.1 cell between consecutive poses."""
    xy = resample(poses[:, :2], 0.1 * costmap.resolution) if len(poses) > 1 else poses[:, :2]
    return costmap.world_to_cell(np.concatenate([xy, poses[:, :2]]))


def check_path(costmap: Costmap, path, start, goal, cfg: PlannerConfig) -> None:
    poses = path.poses
    cells = dense_cells(costmap, poses)
    assert np.all(costmap.geometry.in_bounds(cells))
    assert costmap.data[cells[:, 0], cells[:, 1]].max() < 253
    steps = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    assert steps.max() <= cfg.spacing_m + 1e-9
    assert steps.min() >= 0.9 * steps.max()  # uniform (chords of a smooth curve)
    np.testing.assert_allclose(poses[0, :2], start[:2], atol=1e-9)
    np.testing.assert_allclose(poses[-1, :2], goal[:2], atol=1e-9)
    assert poses[-1, 2] == pytest.approx(float(wrap_angle(goal[2])))
    assert np.all(np.abs(poses[:, 2]) <= math.pi)
    # Headings follow the tangent: each interior heading lies within 0.35 rad of the chord ahead.
    ahead = np.arctan2(*np.diff(poses[:, :2], axis=0)[:, ::-1].T)
    err = np.abs(wrap_angle(poses[1:-1, 2] - ahead[1:]))
    assert err.max() < 0.35


@pytest.fixture(scope="module")
def default_cfg() -> PlannerConfig:
    return PlannerConfig()


def test_plan_through_the_door(costmap, default_cfg):
    start = np.r_[world(costmap, 10, 10), 0.0]
    goal = np.r_[world(costmap, 50, 70), 3.5]  # heading given outside (-pi, pi]
    path = plan(costmap, start, goal, default_cfg)
    check_path(costmap, path, start, goal, default_cfg)
    assert not path.start_moved and not path.goal_moved
    # The cost is A*'s optimum on the same traversal grid, in metres.
    traversal = traversal_costs(costmap.data, default_cfg)
    _, total = astar(traversal, tuple(path.cells[0]), tuple(path.cells[-1]))
    assert path.cost == pytest.approx(total * RES, rel=1e-12)
    # Through the door: some pose lies in the door's columns.
    door_cols = costmap.world_to_cell(path.poses[:, :2])[:, 1]
    assert np.any((door_cols >= 40) & (door_cols <= 41))
    # Smoothing shortens the raw 8-connected path but never below the straight line.
    raw_length = np.sum(np.hypot(*np.diff(costmap.cell_to_world(path.cells), axis=0).T))
    assert np.linalg.norm(goal[:2] - start[:2]) < path.length <= raw_length + 2 * RES


@pytest.mark.parametrize("spacing", [0.03, 0.1])
def test_spacing_and_no_smoothing(costmap, spacing):
    cfg = PlannerConfig(spacing_m=spacing)
    cfg.smoothing.iterations = 0
    start = np.r_[world(costmap, 50, 8), -1.0]
    goal = np.r_[world(costmap, 30, 55), 0.5]
    check_path(costmap, plan(costmap, start, goal, cfg), start, goal, cfg)


def test_goal_in_wall_error_policy_names_the_pose(costmap):
    cfg = PlannerConfig(start_goal_policy="error")
    start = np.r_[world(costmap, 10, 10), 0.0]
    goal = np.r_[world(costmap, 12, 40), 0.0]  # on the inner wall
    with pytest.raises(NoPathError, match=r"goal pose \(1\.025, 2\.625, 0\.000\).*value 254"):
        plan(costmap, start, goal, cfg)
    inscribed = np.r_[world(costmap, 12, 37), 0.0]  # 0.15 m from the wall: 253
    with pytest.raises(NoPathError, match=r"start pose .*inscribed"):
        plan(costmap, inscribed, goal, cfg)


def test_goal_in_wall_nearest_free_policy(costmap):
    cfg = PlannerConfig(start_goal_policy="nearest_free", nearest_free_radius_m=0.5)
    start = np.r_[world(costmap, 10, 10), 0.0]
    goal = np.r_[world(costmap, 12, 40.6), 1.0]  # inside the 2-cell inner wall, right half
    path = plan(costmap, start, goal, cfg)
    assert path.goal_moved and not path.start_moved
    end_cell = costmap.world_to_cell(path.poses[-1, :2])
    assert costmap.data[tuple(end_cell)] < 253
    # The nearest passable cell: the first cell beyond 0.2 m of the wall on the goal's side (right).
    assert end_cell[1] == 46
    assert np.linalg.norm(path.poses[-1, :2] - goal[:2]) <= cfg.nearest_free_radius_m
    assert path.poses[-1, 2] == pytest.approx(1.0)
    assert costmap.data[tuple(dense_cells(costmap, path.poses).T)].max() < 253


def test_nearest_free_radius_too_small(costmap):
    cfg = PlannerConfig(start_goal_policy="nearest_free", nearest_free_radius_m=0.1)
    start = np.r_[world(costmap, 10, 40), 0.0]
    goal = np.r_[world(costmap, 50, 70), 0.0]
    with pytest.raises(NoPathError, match=r"start pose .*nearest_free_radius_m = 0.1 m"):
        plan(costmap, start, goal, cfg)


def test_pose_outside_map(costmap):
    with pytest.raises(NoPathError, match=r"goal pose \(100\.000, 0\.000, 0\.000\) is outside"):
        plan(costmap, np.r_[world(costmap, 10, 10), 0.0], (100.0, 0.0, 0.0))


def test_unreachable_goal(costmap):
    closed = Costmap(costmap.data.copy(), costmap.resolution, costmap.origin)
    closed.data[24:40, 36:46] = 254  # shut the door
    with pytest.raises(NoPathError, match="no path from start pose"):
        plan(closed, np.r_[world(closed, 10, 10), 0.0], np.r_[world(closed, 50, 70), 0.0])


def test_unknown_cells_follow_allow_unknown(costmap):
    data = costmap.data.copy()
    data[1:-1, 20:22] = 255  # an unknown band across the left room
    unknown = Costmap(data, costmap.resolution, costmap.origin)
    start = np.r_[world(unknown, 30, 5), 0.0]
    goal = np.r_[world(unknown, 30, 30), 0.0]
    assert len(plan(unknown, start, goal, PlannerConfig(allow_unknown=True)).poses) > 2
    with pytest.raises(NoPathError):
        plan(unknown, start, goal, PlannerConfig(allow_unknown=False))


def test_traversal_costs_conversion():
    cfg = PlannerConfig(cost_weight=3.0, allow_unknown=False)
    t = traversal_costs(np.array([[0, 126, 252, 253, 254, 255]], dtype=np.uint8), cfg)
    np.testing.assert_allclose(t[0, :3], [1.0, 2.5, 4.0])
    assert np.all(np.isinf(t[0, 3:]))


def test_same_cell_start_and_goal(costmap, default_cfg):
    start = np.r_[world(costmap, 30, 20), 0.0]
    goal = start + np.array([0.01, 0.0, 1.0])
    path = plan(costmap, start, goal, default_cfg)
    assert len(path.cells) == 1
    np.testing.assert_allclose(path.poses[-1], goal)


def test_yaml_config_validates_and_bad_values_name_the_field():
    register_configs()
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        node = compose(config_name="planner/astar").planner
    cfg = to_object(node, "planner")
    assert cfg == PlannerConfig()
    for kwargs, name in [({"heuristic": "manhattan"}, "heuristic"), ({"spacing_m": 0.0}, "spacing_m"),
                         ({"start_goal_policy": "ignore"}, "start_goal_policy")]:
        with pytest.raises(ConfigError, match=name):
            PlannerConfig(**kwargs)


def test_rotated_costmap_frame(costmap, default_cfg):
    rotated = Costmap(costmap.data, costmap.resolution, (3.0, -1.0, 0.7))
    start = np.r_[world(rotated, 10, 10), 0.2]
    goal = np.r_[world(rotated, 50, 70), -2.0]
    path = plan(rotated, start, goal, default_cfg)
    check_path(rotated, path, start, goal, default_cfg)
    # Same cells as the unrotated map: the rotation only changes the frame.
    same = plan(costmap, np.r_[world(costmap, 10, 10), 0.2], np.r_[world(costmap, 50, 70), -2.0],
                default_cfg)
    assert np.array_equal(path.cells, same.cells)
