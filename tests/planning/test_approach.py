"""Heading-aware final approach: collision checks against the simulator's exact rectangle test,
manoeuvres where a witness says one exists, none where a brute-force sweep proves none can."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxwheel.control.reference import REVERSE, segment_motions
from jaxwheel.errors import ConfigError
from jaxwheel.maps.costmap import inflate_costmap
from jaxwheel.maps.grid import OccupancyGrid
from jaxwheel.planning import PlannerConfig, plan
from jaxwheel.planning.approach import (
    approach_field,
    circle_clearance,
    plan_approach,
    pose_clearance,
    pose_free,
    rotation_sweep,
    turn_in_place_free,
    with_goal,
)
from jaxwheel.planning.config import ApproachConfig
from jaxwheel.robot import WheelchairParams
from jaxwheel.sim.collision import CollisionChecker

RES = 0.05
ROBOT = WheelchairParams()
CFG = PlannerConfig()
WINDOW = 0.6  # clearance window of the simulator's checker (m)


def bay_world(bay_width: float = 1.0, room_length: float = 4.0) -> OccupancyGrid:
    """A 6 x 4 m room whose east part is solid except for a dead-end bay along y = 2 (too
    narrow to turn in: the chair needs a 1.57 m circle)."""
    h, w = 80, 120
    d = np.zeros((h, w), np.int8)
    d[0, :] = d[-1, :] = d[:, 0] = d[:, -1] = 100
    x_wall = int(round(room_length / RES))
    d[:, x_wall:] = 100
    lo, hi = int(round((2.0 - bay_width / 2) / RES)), int(round((2.0 + bay_width / 2) / RES))
    d[lo:hi, x_wall:119] = 0
    return OccupancyGrid(d, RES)


def corridor_world(width: float = 0.9) -> OccupancyGrid:
    """A straight 5.5 m corridor along x, ``width`` wide: narrower than the chair is long."""
    h, w = 60, 120
    d = np.full((h, w), 100, np.int8)
    lo, hi = int(round((1.5 - width / 2) / RES)), int(round((1.5 + width / 2) / RES))
    d[lo:hi, 1:119] = 0
    return OccupancyGrid(d, RES)


def costmap_of(grid: OccupancyGrid):
    return inflate_costmap(grid, ROBOT, CFG.costmap)


@pytest.fixture(scope="module")
def bay():
    grid = bay_world()
    return grid, costmap_of(grid), CollisionChecker(grid, ROBOT, WINDOW)


@pytest.fixture(scope="module")
def bay_plan(bay):
    _, costmap, _ = bay
    goal = np.array([5.2, 2.0, math.pi])  # in the bay, facing back into the room
    return goal, plan(costmap, [1.5, 2.0, 0.0], goal, CFG, robot=ROBOT)


def random_room(seed: int, n_boxes: int) -> OccupancyGrid:
    rng = np.random.default_rng(seed)
    d = np.zeros((70, 70), np.int8)
    d[0, :] = d[-1, :] = d[:, 0] = d[:, -1] = 100
    for _ in range(n_boxes):
        r, c = rng.integers(2, 64, size=2)
        hr, hc = rng.integers(1, 6, size=2)
        d[r : r + hr, c : c + hc] = 100
    return OccupancyGrid(d, RES)


# ----------------------------------------------------------------------------- collision checks


@settings(max_examples=15)
@given(st.integers(0, 10_000), st.integers(0, 12))
def test_exact_clearance_matches_the_simulators_rectangle_check(seed, n_boxes):
    grid = random_room(seed, n_boxes)
    checker = CollisionChecker(grid, ROBOT, WINDOW)
    field = approach_field(costmap_of(grid), (1.75, 1.75), 3.0, ROBOT, CFG.approach)
    rng = np.random.default_rng(seed + 1)
    poses = np.column_stack([rng.uniform(0.2, 3.3, (64, 2)), rng.uniform(-np.pi, np.pi, 64)])
    collides, clearance = checker.check_batch(poses)
    mine = pose_clearance(field, poses, cap=WINDOW)
    # Independent implementations (numba here, JAX float32 there) of the same exact geometry.
    np.testing.assert_allclose(mine, clearance, atol=2e-4)
    np.testing.assert_array_equal(mine == 0.0, collides)


@settings(max_examples=15)
@given(st.integers(0, 10_000), st.integers(0, 12), st.floats(0.0, 0.1))
def test_a_pose_the_approach_calls_free_does_not_collide(seed, n_boxes, required):
    grid = random_room(seed, n_boxes)
    checker = CollisionChecker(grid, ROBOT, WINDOW)
    field = approach_field(costmap_of(grid), (1.75, 1.75), 3.0, ROBOT, CFG.approach)
    rng = np.random.default_rng(seed + 2)
    poses = np.column_stack([rng.uniform(0.2, 3.3, (128, 2)), rng.uniform(-np.pi, np.pi, 128)])
    free = pose_free(field, poses, required)
    collides, clearance = checker.check_batch(poses)
    assert not np.any(free & collides)
    # And it is the MPC's measure that decides: covering circles at least ``required`` clear.
    assert np.all(circle_clearance(field, poses[free]) >= required)
    # The circles cover the rectangle, so their clearance never exceeds the exact one by more
    # than the field's grid error bound.
    inside = clearance < WINDOW  # the simulator caps its clearance at the window
    circles = circle_clearance(field, poses[inside])
    assert np.all(circles <= clearance[inside] + 0.92 * RES + 1e-6)


def test_turn_in_place_test_agrees_with_a_dense_exact_sweep(bay):
    grid, costmap, checker = bay
    field = approach_field(costmap, (3.5, 2.0), 3.0, ROBOT, CFG.approach)
    for xy, free_expected in (((2.0, 2.0), True), ((5.2, 2.0), False)):
        sweep = rotation_sweep(xy, 0.0, math.pi - 1e-3, 1e-3)  # ~3000 headings
        collides, _ = checker.check_batch(sweep)
        assert bool(collides.any()) is (not free_expected)
        assert turn_in_place_free(field, xy, 0.0, math.pi - 1e-3) is free_expected


# ----------------------------------------------------------------------------- manoeuvres


def check_manoeuvre(path, goal, checker, spacing=CFG.spacing_m):
    poses = path.poses
    assert path.approach_start >= 0
    collides, clearance = checker.check_batch(poses)
    assert not collides.any() and clearance.min() > 0
    np.testing.assert_allclose(poses[-1, :2], goal[:2], atol=1e-9)
    assert abs(math.remainder(poses[-1, 2] - goal[2], 2 * math.pi)) < 1e-9
    # Continuity: translations at most one spacing, in-place turns in small steps, arcs
    # turning no faster than the largest curvature.
    length, dtheta, _ = segment_motions(poses[path.approach_start:])
    assert length.max() <= spacing + 1e-6
    arc = length > 1e-9
    # (chords of arcs are a little shorter than the arcs)
    assert np.all(np.abs(dtheta[arc]) <= CFG.approach.max_curvature * length[arc] * 1.001 + 1e-9)
    assert np.abs(dtheta).max() <= 0.1


def test_goal_in_a_dead_end_bay_is_reached_backwards(bay, bay_plan):
    grid, _, checker = bay
    goal, path = bay_plan
    # Witness that a manoeuvre exists: turn in the room, reverse straight in (exact check).
    turn = rotation_sweep((3.0, 2.0), 0.0, math.pi - 1e-3, 1e-3)
    back = np.column_stack([np.linspace(3.0, 5.2, 200), np.full(200, 2.0), np.full(200, math.pi)])
    assert not checker.check_batch(np.concatenate([turn, back]))[0].any()
    # The plain plan would turn in place in the bay, which collides.
    assert checker.check_batch(rotation_sweep(goal[:2], 0.0, goal[2] - 1e-3, 1e-3))[0].any()

    check_manoeuvre(path, goal, checker)
    _, _, kind = segment_motions(path.poses[path.approach_start:])
    assert np.any(kind == REVERSE)  # backs into the bay
    in_bay = path.poses[:, 0] > 4.0 + ROBOT.footprint_x_max
    assert np.all(np.cos(path.poses[in_bay, 2] - math.pi) > 0.95)  # facing out all the way
    # The part before the manoeuvre is the A* path itself.
    plain = plan(costmap_of(grid), [1.5, 2.0, 0.0], goal, CFG)
    np.testing.assert_allclose(path.poses[: path.approach_start], plain.poses[: path.approach_start])


def test_no_manoeuvre_where_none_can_exist():
    # In a corridor narrower than the chair's length the heading can never pass +-pi/2 (checked
    # exhaustively on every free lattice position below), so the goal heading pi cannot be
    # reached from heading 0: the approach must report failure, never return a path.
    grid = corridor_world(0.9)
    checker = CollisionChecker(grid, ROBOT, WINDOW)
    xs, ys = np.meshgrid(np.arange(0.1, 5.9, 0.05), np.arange(1.1, 1.9, 0.05))
    for th in (math.pi / 2, -math.pi / 2):
        side = np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, th)])
        assert checker.check_batch(side)[0].all()
    costmap = costmap_of(grid)
    goal = np.array([4.5, 1.5, math.pi])
    cfg = replace(CFG, approach=replace(CFG.approach, max_expansions=4000))
    result = plan_approach(costmap, plan(costmap, [1.0, 1.5, 0.0], goal, cfg).poses,
                           [1.0, 1.5, 0.0], goal, ROBOT, cfg.approach, cfg.spacing_m)
    assert result.poses is None and "failed" in result.note
    # plan() falls back to the plain A* path and says why.
    path = plan(costmap, [1.0, 1.5, 0.0], goal, cfg, robot=ROBOT)
    assert path.approach_start == -1 and "failed" in path.approach_note


def test_free_turn_at_the_goal_keeps_the_plain_path(bay):
    _, costmap, _ = bay
    goal = np.array([2.0, 2.0, math.pi / 2])  # the middle of the room
    with_robot = plan(costmap, [1.0, 1.0, 0.0], goal, CFG, robot=ROBOT)
    plain = plan(costmap, [1.0, 1.0, 0.0], goal, CFG)
    assert with_robot.approach_start == -1 and "free" in with_robot.approach_note
    np.testing.assert_array_equal(with_robot.poses, plain.poses)
    # (the narrow-passage search, jaxwheel.planning.passages, off as well: the bay is narrow)
    disabled = replace(CFG, approach=replace(CFG.approach, enabled=False),
                       passages=replace(CFG.passages, enabled=False))
    np.testing.assert_array_equal(plan(costmap, [1.0, 1.0, 0.0], [5.2, 2.0, math.pi],
                                       disabled, robot=ROBOT).poses,
                                  plan(costmap, [1.0, 1.0, 0.0], [5.2, 2.0, math.pi], CFG).poses)


def test_a_robot_that_cannot_reverse_is_given_no_reverse_manoeuvre(bay, bay_plan):
    # Backing into the bay is the only way to face out of it: a robot that cannot reverse
    # (v_min = 0, BARN's Jackal) gets no manoeuvre it cannot drive, the wheelchair gets it.
    _, costmap, _ = bay
    goal, _ = bay_plan
    start = np.array([1.5, 2.0, 0.0])
    plain = plan(costmap, start, goal, CFG).poses
    forward_only = replace(ROBOT, v_min=0.0)
    for robot, found in ((forward_only, False), (ROBOT, True)):
        result = plan_approach(costmap, plain, start, goal, robot, CFG.approach, CFG.spacing_m)
        assert (result.poses is not None) == found, result.note


def test_committed_replan_continues_from_the_current_pose(bay, bay_plan):
    _, costmap, checker = bay
    goal, path = bay_plan
    # Part-way in, reversing: the chair faces the room while inside the bay's mouth.
    current = np.array([4.3, 2.0, math.pi])
    again = plan(costmap, current, goal, CFG, robot=ROBOT, approach_committed=True)
    check_manoeuvre(again, goal, checker)
    np.testing.assert_allclose(again.poses[0], current)
    _, _, kind = segment_motions(again.poses)
    assert np.all(kind[np.hypot(*np.diff(again.poses[:, :2], axis=0).T) > 1e-9] == REVERSE)


@settings(max_examples=20)
@given(st.integers(0, 10_000), st.integers(0, 8), st.floats(-math.pi, math.pi))
def test_returned_manoeuvres_never_pass_through_obstacles(seed, n_boxes, goal_heading):
    grid = random_room(seed, n_boxes)
    checker = CollisionChecker(grid, ROBOT, WINDOW)
    costmap = costmap_of(grid)
    rng = np.random.default_rng(seed + 3)
    start, goal = (np.array([*rng.uniform(0.6, 2.9, 2), rng.uniform(-np.pi, np.pi)])
                   for _ in range(2))
    goal[2] = goal_heading
    if checker.check(start)[0] or checker.check(goal)[0]:
        return
    cfg = replace(CFG.approach, max_expansions=3000)
    try:
        a_star = plan(costmap, start, goal, CFG)
    except Exception:  # noqa: BLE001 - no A* path: nothing to approach
        return
    result = plan_approach(costmap, a_star.poses, start, goal, ROBOT, cfg, CFG.spacing_m)
    if result.poses is None:
        return
    field = with_goal(approach_field(costmap, goal[:2], cfg.search_radius_m + 1.0, ROBOT, cfg),
                      goal)
    manoeuvre = result.poses[result.start_index:]
    assert not checker.check_batch(manoeuvre)[0].any()
    assert np.all(pose_free(field, manoeuvre[1:]))  # the link's first pose is the join target
    np.testing.assert_allclose(manoeuvre[-1, :2], a_star.poses[-1, :2], atol=1e-9)


def test_approach_config_validation_names_the_field():
    with pytest.raises(ConfigError, match="n_curvatures"):
        ApproachConfig(n_curvatures=4)
    with pytest.raises(ConfigError, match="reverse_penalty"):
        ApproachConfig(reverse_penalty=0.5)
    with pytest.raises(ConfigError, match="xy_resolution_m"):
        ApproachConfig(xy_resolution_m=0.0)
    with pytest.raises(ConfigError, match="primitive_length_m"):
        ApproachConfig(primitive_length_m=5.0, search_radius_m=3.0)


@pytest.mark.parametrize("fill", [0.0, 0.1, 1.0])
def test_crop_sdf_is_the_maps_field(fill):
    """The crop's field is built on the host (no device round trip, no compile per crop size)
    with the same values as jaxwheel.maps.sdf.signed_distance_field, empty and full crops too."""
    from jaxwheel.maps.sdf import signed_distance_field
    from jaxwheel.planning.approach import _crop_sdf

    occupied = np.random.default_rng(3).random((37, 37)) < fill
    grid = OccupancyGrid(np.where(occupied, 100, 0).astype(np.int8), RES, (0.0, 0.0, 0.0))
    reference = np.asarray(signed_distance_field(grid).values, dtype=np.float64)
    np.testing.assert_array_equal(_crop_sdf(occupied, RES), reference)


def test_a_direct_join_never_steps_sideways():
    """A target 0.6 m behind the root and 7 cm beside it. Before, the search drove straight
    back and joined it 1 cm across for 0.4 cm along, a sideways step the chair cannot drive
    (office_gap_03 stalled on such a join); a join's chord must run along the mean of its
    two headings (``direct_join_lateral_ratio``)."""
    from jaxwheel.planning.approach import search_manoeuvre

    costmap = costmap_of(bay_world())
    cfg = replace(CFG.approach, direct_join=True, max_expansions=3000)
    field = approach_field(costmap, (2.0, 2.0), 1.5, ROBOT, cfg)
    root, target = np.array([2.0, 2.0, 0.0]), np.array([1.4, 2.07, 0.0])
    manoeuvre, tgt, n, status = search_manoeuvre(field, cfg, root, target[None], [0.0],
                                                 CFG.spacing_m)
    assert status == 1 and tgt == 0, n
    d = manoeuvre[0, :2] - target[:2]
    mean = target[2] + 0.5 * math.remainder(manoeuvre[0, 2] - target[2], 2 * math.pi)
    along = d[0] * math.cos(mean) + d[1] * math.sin(mean)
    across = -d[0] * math.sin(mean) + d[1] * math.cos(mean)
    assert abs(across) <= cfg.direct_join_lateral_ratio * abs(along) + 1e-9
    np.testing.assert_allclose(manoeuvre[-1], root)
