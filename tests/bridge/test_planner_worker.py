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


def bay_world(blocked_at: float | None = None) -> OccupancyGrid:
    """A 6 x 4 m room whose east part is solid but for a 1 m bay along y = 2 (too narrow to
    turn in); ``blocked_at``: a box in the room at that x, on the bay's axis."""
    d = np.zeros((80, 120), np.int8)
    d[0, :] = d[-1, :] = d[:, 0] = d[:, -1] = 100
    d[:, 80:] = 100
    d[30:50, 80:119] = 0
    if blocked_at is not None:
        c = int(round(blocked_at / RES))
        d[38:42, c:c + 4] = 100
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
    # A new obstacle on the manoeuvre ahead: replanned (committed) from the current pose.
    ahead = poses[path.approach_start + 2:]
    x_block = float(ahead[len(ahead) // 2, 0])
    blocked = inputs(bay_world(blocked_at=x_block))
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
