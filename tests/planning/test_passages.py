"""Narrow passages: the footprint-aware path through doors and the passability verdict.

Maps are built with numpy (0.05 m cells). Every returned pose is checked with the simulator's
exact rectangle test (jaxwheel.sim.collision.CollisionChecker), independent of the planner's.
"""

import json
from pathlib import Path

import numpy as np
import pytest

from jaxwheel.config import CONFIG_DIR
from jaxwheel.control.interface import STATUS_OK, ControlOutput
from jaxwheel.data import data_path
from jaxwheel.errors import ConfigError
from jaxwheel.maps import load_map
from jaxwheel.maps.costmap import inflate_costmap
from jaxwheel.maps.grid import OccupancyGrid
from jaxwheel.planning import NoPathError, PlannerConfig, plan
from jaxwheel.planning.config import PassageConfig
from jaxwheel.planning.passages import PassageTooNarrowError, cross_widths, obstacle_distance
from jaxwheel.robot import WheelchairParams
from jaxwheel.sim.collision import CollisionChecker
from jaxwheel.sim.config import SimConfig
from jaxwheel.sim.episode import Navigator

RES = 0.05
ROBOT = WheelchairParams()
CFG = PlannerConfig()
MARGIN = CFG.passages.min_margin_m
WALL = 0.15
ALIGN_TOL = np.radians(15.0)


def _free(d, origin, x0, x1, y0, y1):
    ox, oy = origin
    d[int(round((y0 - oy) / RES)):int(round((y1 - oy) / RES)),
      int(round((x0 - ox) / RES)):int(round((x1 - ox) / RES))] = 0


def door_grid(widths, ys=(0.0,)):
    """Rooms x in [-4, 4], y in [-3, 3] split by a wall at x in [0, 0.15] with doors of
    ``widths`` centred at ``ys``."""
    origin = (-4.0, -3.0)
    d = np.full((120, 160), 100, np.int8)
    _free(d, origin, -3.95, -0.0, -2.95, 2.95)
    _free(d, origin, WALL, 3.95, -2.95, 2.95)
    for w, y in zip(widths, ys, strict=True):  # exactly round(w / RES) cells wide
        r0 = int(round((y - w / 2 - origin[1]) / RES))
        d[r0 : r0 + int(round(w / RES)), 80:83] = 0
    return OccupancyGrid(d, RES, (*origin, 0.0))


def side_door_grid(corridor=1.4, door=0.85):
    """A corridor along x (y in [-0.7, 0.7]) with a door at x = 4 in its north wall into a
    room."""
    origin = (0.0, -0.8)
    d = np.full((int(round(4.6 / RES)), 160), 100, np.int8)
    _free(d, origin, 0.1, 7.9, -corridor / 2, corridor / 2)
    _free(d, origin, 4.0 - door / 2, 4.0 + door / 2, corridor / 2, corridor / 2 + WALL)
    _free(d, origin, 2.0, 6.0, corridor / 2 + WALL, corridor / 2 + WALL + 3.0)
    return OccupancyGrid(d, RES, (*origin, 0.0))


def plan_on(grid, start, goal, cfg=CFG):
    return plan(inflate_costmap(grid, ROBOT, cfg.costmap), start, goal, cfg, robot=ROBOT)


def in_door(poses, axis: int, entry: float):
    """Poses whose footprint spans the whole door (front corners past the wall's far face, rear
    corners before its near face), along world axis ``axis`` (0 = x, 1 = y)."""
    hw, c, s = ROBOT.footprint_half_width, np.cos(poses[:, 2]), np.sin(poses[:, 2])

    def along(u):  # the two corners at body x = u, along the axis
        return np.stack([poses[:, axis] + (c if axis == 0 else s) * u
                         + k * hw * (-s if axis == 0 else c) for k in (-1, 1)], 1)

    return (along(ROBOT.footprint_x_max).min(1) > entry + WALL) & (
        along(ROBOT.footprint_x_min).max(1) < entry)


def assert_clear(grid, poses):
    checker = CollisionChecker(grid, ROBOT, 1.0)
    clearance = np.array([checker.check(p)[1] for p in poses])
    assert clearance.min() >= MARGIN - 1e-6, (clearance.min(), int(clearance.argmin()))


@pytest.fixture(scope="module")
def door_080_path():
    grid = door_grid([0.80])
    return grid, plan_on(grid, (-2.0, 1.0, -np.pi / 4), (2.5, 0.0, 0.0))


def test_door_080_with_offset_is_centred_aligned_and_clear(door_080_path):
    grid, path = door_080_path
    assert path.passages, path.passage_note
    poses = path.poses
    assert np.allclose(poses[-1, :2], (2.5, 0.0)) and np.hypot(*(poses[0, :2] - (-2.0, 1.0))) < 0.1
    assert_clear(grid, poses)
    inside = in_door(poses, 0, 0.0)
    assert inside.sum() > 5
    assert np.max(np.abs(poses[inside, 2])) <= ALIGN_TOL
    # The rear axle crosses the wall within a few cm of the door's centre line.
    crossing = np.abs(poses[:, 0] - 0.5 * WALL) < 0.05
    assert np.max(np.abs(poses[crossing, 1])) < 0.04


def test_plain_path_would_clip_the_door_without_passages():
    grid = door_grid([0.80])
    cfg = PlannerConfig(passages=PassageConfig(enabled=False))
    path = plan_on(grid, (-2.0, 1.0, -np.pi / 4), (2.5, 0.0, 0.0), cfg)
    checker = CollisionChecker(grid, ROBOT, 1.0)
    assert min(checker.check(p)[1] for p in path.poses) < MARGIN  # what the search fixes


def test_side_door_off_a_corridor_needs_a_90_degree_turn():
    grid = side_door_grid()
    path = plan_on(grid, (1.0, 0.0, 0.0), (4.0, 2.5, np.pi / 2))
    assert path.passages, path.passage_note
    poses = path.poses
    assert_clear(grid, poses)
    inside = in_door(poses, 1, 0.7)
    assert inside.sum() > 5
    heading_error = np.abs(np.angle(np.exp(1j * (poses[inside, 2] - np.pi / 2))))
    assert np.max(heading_error) <= ALIGN_TOL
    assert np.allclose(poses[-1], (4.0, 2.5, np.pi / 2), atol=1e-6)


@pytest.mark.parametrize("width", [0.55, 0.60])
def test_too_narrow_door_gives_the_verdict(width):
    # 0.55 m: the inscribed inflation closes the door (no A* path); 0.60 m: A* passes it, but it
    # is narrower than 0.554 + 2 x 0.03 m.
    grid = door_grid([width])
    with pytest.raises(PassageTooNarrowError) as info:
        plan_on(grid, (-2.0, 1.0, -np.pi / 4), (2.5, 0.0, 0.0))
    err = info.value
    assert err.clear_width_m == pytest.approx(width, abs=1e-3)
    assert err.required_width_m == pytest.approx(0.554 + 2 * MARGIN)
    assert abs(err.location[0] - 0.5 * WALL) <= 0.15 and abs(err.location[1]) <= width / 2
    msg = str(err)
    assert f"{width:.2f} m clear" in msg and "the chair needs 0.614 m" in msg
    assert f"({err.location[0]:.2f}, {err.location[1]:.2f})" in msg


def test_no_verdict_at_a_gap_of_cells_never_observed():
    # A wall seen but for one cell: no door yet, so no verdict, only "no path" (the loop waits
    # for the map); with the gap observed free it is a 0.05 m passage.
    grid = door_grid([0.05])
    unknown = np.zeros(grid.data.shape, bool)
    unknown[grid.data.shape[0] // 2, 80:83] = True
    costmap = inflate_costmap(grid, ROBOT, CFG.costmap)
    start, goal = (-2.0, 0.0, 0.0), (2.0, 0.0, 0.0)
    with pytest.raises(NoPathError) as info:
        plan(costmap, start, goal, CFG, robot=ROBOT, unknown=unknown)
    assert not isinstance(info.value, PassageTooNarrowError)
    with pytest.raises(PassageTooNarrowError, match="0.05 m clear"):
        plan(costmap, start, goal, CFG, robot=ROBOT)


def test_too_narrow_door_is_avoided_when_a_wide_one_exists():
    grid = door_grid([0.60, 1.0], ys=(0.0, 2.0))
    path = plan_on(grid, (-2.0, 0.0, 0.0), (2.0, 0.0, 0.0))
    crossing = path.poses[np.argmin(np.abs(path.poses[:, 0] - 0.5 * WALL)), 1]
    assert crossing == pytest.approx(2.0, abs=0.3)
    assert_clear(grid, path.poses)


def test_cross_widths_measures_the_free_width_between_walls():
    grid = door_grid([0.80])
    od = obstacle_distance(inflate_costmap(grid, ROBOT, CFG.costmap))
    xy = np.array([[0.075, y] for y in (-0.3, -0.1, 0.0, 0.2)])
    assert np.allclose(cross_widths(od, xy, 2.0), 0.80, atol=RES / 32)


def test_bad_passage_config_names_the_field():
    with pytest.raises(ConfigError, match="min_margin_m"):
        PassageConfig(min_margin_m=-0.01)
    with pytest.raises(ConfigError, match="max_reroutes"):
        PassageConfig(max_reroutes=-1)


class Still:
    """A controller that stands still (the verdict comes from the planner)."""

    name = "still"

    def reset(self):
        pass

    def set_plan(self, path):
        pass

    def compute(self, inp):
        return ControlOutput(command=np.zeros(2), status=STATUS_OK)


def test_episode_ends_safe_stop_with_the_verdict_at_once():
    sim = SimConfig(map_known=True, time_limit_s=30.0)
    nav = Navigator(ROBOT, sim, PlannerConfig(), controller=Still())
    s = nav.run(door_grid([0.55]), [-2.0, 1.0, -np.pi / 4], [[2.5, 0.0, 0.0]]).summary
    assert s.outcome == "safe_stop"
    assert "0.55 m clear, the chair needs 0.614 m" in s.message
    assert s.sim_time_s <= 2 * sim.dt  # at the first plan, not after no_path_timeout_s


# ------------------------------------------------------- verdicts on partly mapped narrow48 maps


def _suite_case(name):
    """A narrow48 entry's map (as an editable array), start, goal, true clear width."""
    suite = json.loads((Path(CONFIG_DIR) / "suites" / "narrow48.json").read_text())
    entry = next(e for e in suite["episodes"] if e["name"] == name)
    grid = load_map(data_path(f"narrow/{name}.yaml"))
    return grid, np.array(grid.data), entry["start"], entry["goal"], entry["clear_width_m"]


def _verdict_on(grid, data, start, goal):
    costmap = inflate_costmap(OccupancyGrid(data, grid.resolution, grid.origin), ROBOT,
                              CFG.costmap)
    with pytest.raises(PassageTooNarrowError) as info:
        plan(costmap, start, goal, CFG, robot=ROBOT, unknown=data < 0)
    return info.value


def test_verdict_is_at_the_door_not_at_a_crevice_of_a_partly_mapped_wall():
    # corner_door_00 as the chair first maps it: the wall's face seen with a 2-cell crevice
    # (unobserved behind) nearer the start than the 0.45 m door. The shortest way through the
    # inflation took the crevice: "passage at (5.12, 1.78): 0.10 m clear"; the widest way
    # takes the door.
    grid, data, start, goal, width = _suite_case("corner_door_00")
    data[36:, :] = -1
    data[35:38, 106:115] = 0  # the door (rows 35-37, cols 106-114), seen free
    data[35, 102:104] = 0
    err = _verdict_on(grid, data, start, goal)
    assert err.clear_width_m == pytest.approx(width, abs=0.005)
    assert np.allclose(err.location, (5.525, 1.80), atol=0.06)  # in the door


def test_verdict_at_a_desk_gap_with_an_unobserved_corner_cell():
    # office_gap_01 part-mapped: desks seen from the start's side only, the lower desk's top
    # row mapped free but for its corner cell, the cell above that unobserved. The shortest way
    # hugged the corner, whose cross-sections met the unobserved cell or ran diagonally
    # (>= 0.636 m): no verdict, "no path from start pose ...". The gap's observed cells bound
    # its width: the verdict at the gap, as mapped there (0.45 m true, 0.50 m with the free row).
    grid, data, start, goal, width = _suite_case("office_gap_01")
    data[:30, 60:74] = -1
    data[41:, 61:73] = -1
    data[30, 59:74] = 0
    data[31, 58] = -1
    err = _verdict_on(grid, data, start, goal)
    assert width - 0.005 <= err.clear_width_m <= width + RES + 0.005
    assert 2.9 <= err.location[0] <= 3.3 and 1.55 <= err.location[1] <= 2.0


def test_verdict_at_a_desk_gap_whose_far_desk_is_unobserved_but_its_end():
    # office_gap_01 as the RS-Helios maps it from the start: of the lower desk only its end
    # column is seen. The ray across from the upper desk passes beside that column's top
    # (2 m, no verdict: "no path from start pose ..."); measured between the two sides, the
    # gap between the column's top and the upper desk's corner is the 0.45 m it is.
    grid, data, start, goal, width = _suite_case("office_gap_01")
    data[:31, 59:72] = -1
    err = _verdict_on(grid, data, start, goal)
    assert err.clear_width_m == pytest.approx(width, abs=0.005)
    assert 2.8 <= err.location[0] <= 3.3 and 1.55 <= err.location[1] <= 2.0


@pytest.mark.parametrize("name", ["door_00", "door_01", "side_door_00", "side_door_01",
                                  "corner_door_00", "corner_door_01", "office_gap_00",
                                  "office_gap_01"])
def test_infeasible_narrow48_verdicts_give_the_true_width(name):
    grid, data, start, goal, width = _suite_case(name)
    # To the message's 0.01 m (a cross-section a little off the axis reads up to ~2 mm more).
    assert _verdict_on(grid, data, start, goal).clear_width_m == pytest.approx(width, abs=0.005)


def test_passage_manoeuvre_starts_at_the_chairs_own_heading():
    """office_gap_06: the A* path leaves the chair at 0.32 rad, the chair faces -0.64 rad. The
    join to a path pose costs the turn to its tangent, so the manoeuvre starts from the chair's
    pose and heading (before, it joined the path pose at the chair's feet, cost 0, and the
    controller drove off the plan making the 55 degree turn)."""
    grid = load_map(data_path("narrow/office_gap_06.yaml"))
    start = np.array([1.225, 1.975, -0.6408])
    path = plan_on(grid, start, np.array([4.775, 2.975, 1.589]))
    assert path.passages, path.passage_note
    first = path.passages[0][0]
    assert np.allclose(path.poses[first - 1], start, atol=1e-6) or np.allclose(
        path.poses[0], start, atol=1e-6)
    assert abs(float(np.angle(np.exp(1j * (path.poses[0, 2] - start[2]))))) < 0.1


def test_a_robot_that_cannot_reverse_gets_a_forward_manoeuvre():
    """BARN's Jackal (v_min = 0): the passage search drives forwards only. barn_192's manoeuvre
    backed up 0.2 m, which the Jackal could not drive, and it stood there until 'no progress';
    the wheelchair's manoeuvre from this start reverses 5 times."""
    from dataclasses import replace

    from jaxwheel.control.reference import REVERSE, segment_motions

    grid, start, goal = door_grid([0.80]), (-1.0, -1.5, np.pi / 3), (2.5, 0.0, 0.0)
    forward_only = replace(ROBOT, v_min=0.0)
    path = plan(inflate_costmap(grid, forward_only, CFG.costmap), start, goal, CFG,
                robot=forward_only)
    assert path.passages, path.passage_note
    assert not np.any(segment_motions(path.poses)[2] == REVERSE)
    assert_clear(grid, path.poses)
    assert np.any(segment_motions(plan_on(grid, start, goal).poses)[2] == REVERSE)
