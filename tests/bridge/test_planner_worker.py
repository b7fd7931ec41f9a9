"""The bridge's replanning keeps a heading-aware manoeuvre being driven, like the simulator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from jaxwheel.bridge.planner_worker import ManoeuvreKeeper
from jaxwheel.control.reference import REVERSE, segment_motions
from jaxwheel.maps.grid import OccupancyGrid
from jaxwheel.maps.sdf import signed_distance_field
from jaxwheel.planning import PlannerConfig
from jaxwheel.robot import WheelchairParams

RES = 0.05
ROBOT = WheelchairParams()
CFG = PlannerConfig()
GOAL = np.array([5.2, 2.0, math.pi])  # in a dead-end bay, facing back into the room
MOUTH = np.array([4.0, 2.0])  # where the bay opens into the room


def bay_world(blocked_at=None) -> OccupancyGrid:
    """A 6 x 4 m room whose east part is solid but for a 1 m bay along y = 2 (too narrow to
    turn in); ``blocked_at``: a 0.2 m box in the room centred at that (x, y)."""
    d = np.zeros((80, 120), np.int8)
    d[0, :] = d[-1, :] = d[:, 0] = d[:, -1] = 100
    d[:, 80:] = 100
    d[30:50, 80:119] = 0
    if blocked_at is not None:
        r, c = (int(round(v / RES)) - 2 for v in (blocked_at[1], blocked_at[0]))
        d[r:r + 4, c:c + 4] = 100
    return OccupancyGrid(d, RES)


def inputs(grid):
    return grid, np.asarray(signed_distance_field(grid).values, np.float32)


@pytest.fixture(scope="module")
def first():
    keeper = ManoeuvreKeeper(ROBOT, CFG, blocked_check_m=4.0)
    path = keeper.plan(0, *inputs(bay_world()), np.array([1.5, 2.0, 0.0]), GOAL)
    return keeper, path


def test_the_bridge_plans_the_final_approach(first):
    _, path = first
    assert path.approach_start >= 0  # the plain A* path would turn in place in the bay
    _, _, kind = segment_motions(np.asarray(path.poses)[path.approach_start:])
    assert np.any(kind == REVERSE)


def test_a_manoeuvre_being_driven_is_kept_until_blocked(first):
    keeper, path = first
    poses = np.asarray(path.poses)
    on = poses[path.approach_start + 2]  # the chair is part-way through the manoeuvre
    assert keeper.on_manoeuvre(0, on)
    again = keeper.plan(0, *inputs(bay_world()), on, GOAL)
    assert again is path  # not replanned on the clock
    # A new obstacle on the manoeuvre ahead, in the open room (>= 0.5 m ahead, the pose farthest
    # from the bay's mouth; a box near the mouth would leave no way in, the planner's verdict):
    # replanned (committed) from the current pose.
    ahead = poses[path.approach_start + 2:]
    along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(ahead[:, :2], axis=0).T))])
    candidates = ahead[along >= 0.5]
    box = candidates[np.argmax(np.hypot(*(candidates[:, :2] - MOUTH).T)), :2]
    blocked = inputs(bay_world(blocked_at=box))
    assert keeper.blocked(on, blocked[1], blocked[0])
    replanned = keeper.plan(0, *blocked, on, GOAL)
    assert replanned is not path
    # A new goal sequence plans afresh.
    assert not keeper.on_manoeuvre(1, on)


def test_before_the_manoeuvre_replans_run_on_the_clock():
    keeper = ManoeuvreKeeper(ROBOT, CFG, blocked_check_m=4.0)
    start = np.array([1.5, 2.0, 0.0])
    path = keeper.plan(0, *inputs(bay_world()), start, GOAL)
    assert not keeper.on_manoeuvre(0, start)
    nearer = np.asarray(path.poses)[max(path.approach_start - 5, 0)]  # still on the A* part
    assert not keeper.on_manoeuvre(0, nearer)
    assert keeper.plan(0, *inputs(bay_world()), nearer, GOAL) is not path  # replanned


def door_world(blocked_at=None) -> OccupancyGrid:
    """Two 4 x 6 m rooms (x < 0, x > 0.15) joined by a 0.80 m door centred at y = 0 in the
    wall between them (the chair is 0.554 m wide); ``blocked_at``: a 0.2 m box at (x, y)."""
    d = np.full((120, 160), 100, np.int8)  # origin (-4, -3)
    d[1:119, 1:80] = 0
    d[1:119, 83:159] = 0
    d[52:68, 80:83] = 0
    if blocked_at is not None:
        r, c = (int(round((v + o) / RES)) - 2 for v, o in ((blocked_at[1], 3.0),
                                                           (blocked_at[0], 4.0)))
        d[r:r + 4, c:c + 4] = 100
    return OccupancyGrid(d, RES, (-4.0, -3.0, 0.0))


DOOR_START, DOOR_GOAL = np.array([-2.0, 1.0, -math.pi / 4]), np.array([2.5, 0.0, 0.0])


@pytest.fixture(scope="module")
def through_the_door():
    keeper = ManoeuvreKeeper(ROBOT, CFG, blocked_check_m=4.0)
    path = keeper.plan(0, *inputs(door_world()), DOOR_START, DOOR_GOAL)
    assert path.passages and path.approach_start < 0, path.passage_note
    return keeper, path


def _along(poses):
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(poses[:, :2], axis=0).T))])


def test_a_passage_manoeuvre_being_driven_is_kept_until_blocked(through_the_door):
    keeper, path = through_the_door
    (first, last), = path.passages
    poses = np.asarray(path.poses)
    s = _along(poses)
    i = int(np.searchsorted(s, 0.5))  # 0.5 m into the manoeuvre, still in the first room
    assert first <= i < last and keeper.driving(0, poses[i]) == "passage"
    assert keeper.plan(0, *inputs(door_world()), poses[i], DOOR_GOAL) is path  # not on the clock
    # A box on the manoeuvre 0.5 m ahead, well before the door: replanned from the chair's pose.
    box = poses[int(np.searchsorted(s, s[i] + 0.5)), :2]
    assert box[0] < -1.0
    blocked = inputs(door_world(blocked_at=box))
    assert keeper.blocked(poses[i], blocked[1], blocked[0])
    replanned = keeper.plan(0, *blocked, poses[i], DOOR_GOAL)
    assert replanned is not path and np.allclose(replanned.poses[0, :2], poses[i, :2], atol=0.05)


def test_a_passage_manoeuvre_left_behind_is_replanned_on_the_clock(through_the_door):
    _, path = through_the_door
    keeper = ManoeuvreKeeper(ROBOT, CFG, blocked_check_m=4.0)
    keeper.path, keeper.seq = path, 0
    (_, last), = path.passages
    past = np.asarray(path.poses)[last + 3]  # through the door, past the manoeuvre
    assert keeper.driving(0, past) == ""
    assert keeper.plan(0, *inputs(door_world()), past, DOOR_GOAL) is not path
