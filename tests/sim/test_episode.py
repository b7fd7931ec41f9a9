"""The closed loop: outcome rules with scripted controllers, and full episodes with the MPC.

One module-scoped Navigator (the MPC compiled once) runs the MPC episodes; the scripted
controllers need no MPC, so their navigators are cheap.
"""

import numpy as np
import pytest

from jaxwheel.control import ControllerConfig
from jaxwheel.control.interface import STATUS_OK, STATUS_STOPPED, ControlOutput
from jaxwheel.errors import ConfigError
from jaxwheel.maps.config import LidarConfig
from jaxwheel.maps.grid import OccupancyGrid
from jaxwheel.planning import PlannerConfig
from jaxwheel.robot import WheelchairParams
from jaxwheel.sim.collision import CollisionChecker
from jaxwheel.sim.config import GoalToleranceConfig, PedestrianConfig, SimConfig
from jaxwheel.sim.episode import Navigator
from jaxwheel.sim.goals import GoalSequence
from jaxwheel.sim.stages import ReplanPolicy

RES = 0.05
ROBOT = WheelchairParams()
# A smaller MPC than the default keeps compilation short; it still drives these rooms.
FAST_MPC = ControllerConfig(horizon=20, dt=0.15, solver=dict(n_iters=10, n_samples=128))


def sim_config(**fields) -> SimConfig:
    """The planar scan and the true pose: these tests are about the episode loop, not sensing
    (tests/sim/test_sensing3d.py and test_localization.py test the defaults' RS-Helios and
    KISS-ICP)."""
    return SimConfig(lidar=LidarConfig(model="planar"), localization="true", **fields)


def room(width_m=7.0, height_m=3.0):
    h, w = int(round(height_m / RES)), int(round(width_m / RES))
    d = np.zeros((h, w), np.int8)
    d[0, :] = d[-1, :] = d[:, 0] = d[:, -1] = 100
    return d


class Scripted:
    """A controller that sends a fixed command (and optionally a fixed status)."""

    name = "scripted"

    def __init__(self, command, status=STATUS_OK, message=""):
        self.command = np.asarray(command, float)
        self.status = status
        self.message = message
        self.resets = 0

    def reset(self):
        self.resets += 1

    def set_plan(self, path):
        self.path = path

    def compute(self, inp):
        return ControlOutput(command=self.command.copy(), status=self.status, message=self.message)


def scripted_nav(command, sim=None, **kw):
    sim = sim or sim_config(map_known=True, time_limit_s=20.0)
    ctrl = Scripted(command, **kw)
    return Navigator(ROBOT, sim, PlannerConfig(), controller=ctrl), ctrl


GRID = OccupancyGrid(room(), RES)


def test_driving_into_a_wall_is_a_collision_at_first_contact():
    nav, _ = scripted_nav([0.4, 0.0])
    rec = nav.run(GRID, [5.0, 1.5, 0.0], [[6.0, 1.5, 0.0]])
    s = rec.summary
    assert s.outcome == "collision"
    assert s.min_clearance_m == 0.0
    checker = CollisionChecker(GRID, ROBOT, 0.6)
    assert checker.check(rec.pose_true[-1])[0]
    assert not checker.check(rec.pose_true[-2])[0]
    # The nose reached the wall (x = 6.95 minus the 0.735 m front overhang).
    assert rec.pose_true[-1, 0] == pytest.approx(6.95 - ROBOT.footprint_x_max, abs=0.05)


def test_standing_still_is_a_safe_stop_or_a_timeout():
    nav, _ = scripted_nav([0.0, 0.0], sim=sim_config(map_known=True, time_limit_s=30.0,
                                                     stall_timeout_s=5.0))
    s = nav.run(GRID, [1.0, 1.5, 0.0], [[5.0, 1.5, 0.0]]).summary
    assert s.outcome == "safe_stop" and "no progress" in s.message
    assert s.sim_time_s == pytest.approx(5.0, abs=0.11) and s.min_clearance_m > 0
    nav, _ = scripted_nav([0.0, 0.0], sim=sim_config(map_known=True, time_limit_s=3.0))
    s = nav.run(GRID, [1.0, 1.5, 0.0], [[5.0, 1.5, 0.0]]).summary
    assert s.outcome == "timeout" and s.sim_time_s == pytest.approx(3.0, abs=0.11)


def test_controller_safe_stop_is_retried_then_reported():
    nav, ctrl = scripted_nav([0.0, 0.0], status=STATUS_STOPPED, message="solver failed")
    s = nav.run(GRID, [1.0, 1.5, 0.0], [[5.0, 1.5, 0.0]]).summary
    assert s.outcome == "safe_stop" and s.message == "solver failed"
    assert ctrl.resets == 1 + nav.sim.recovery_attempts  # episode start + each re-sent goal


def test_bad_poses_are_config_errors():
    nav, _ = scripted_nav([0.0, 0.0])
    with pytest.raises(ConfigError, match="start.*occupied"):
        nav.run(GRID, [6.6, 1.5, 0.0], [[3.0, 1.5, 0.0]])
    with pytest.raises(ConfigError, match="goal.*off the map"):
        nav.run(GRID, [1.0, 1.5, 0.0], [[30.0, 1.5, 0.0]])
    with pytest.raises(ConfigError, match="start.*finite"):
        nav.run(GRID, [np.nan, 1.5, 0.0], [[3.0, 1.5, 0.0]])


# The east wall's inner face is at x = 6.95; the nose (footprint_x_max 0.735 m ahead) of a chair
# at x = 6.4 facing east is 0.185 m deep in it.
GOAL_IN_WALL = [6.4, 1.5, 0.0]


def test_goal_in_collision_is_an_input_error_with_policy_error():
    nav, _ = scripted_nav([0.0, 0.0])
    nav.planner_cfg = PlannerConfig(start_goal_policy="error")
    with pytest.raises(ConfigError) as info:
        nav.run(GRID, [1.0, 1.5, 0.0], [[3.0, 1.5, 0.0], GOAL_IN_WALL])
    message = str(info.value)
    # Named by index and pose, with its penetration depth (on a half-cell lattice: 0.20 m).
    # The move keeps the covering circles (0.18 m beyond the nose) 10 cm clear: x = 5.925.
    assert message.startswith("goal 1 (6.40, 1.50, 0.00) is in collision (footprint clearance "
                              "-0.20 m); planner.start_goal_policy=nearest_free would move it to "
                              "(5.93, 1.50, 0.00)"), message
    # The start check reuses the same footprint test and says how deep it is, whatever the policy.
    with pytest.raises(ConfigError, match=r"start.*occupied.*footprint clearance -0\.20 m"):
        nav.run(GRID, GOAL_IN_WALL, [[3.0, 1.5, 0.0]])


def test_goal_in_collision_becomes_an_error_row_in_an_evaluation(tmp_path):
    from jaxwheel.maps.io import save_map
    from jaxwheel.sim.app import run_spec
    from jaxwheel.sim.suite import EpisodeSpec

    nav, _ = scripted_nav([0.0, 0.0])
    nav.planner_cfg = PlannerConfig(start_goal_policy="error")
    spec = EpisodeSpec("wall", str(save_map(GRID, tmp_path / "room.yaml")),
                       np.array([1.0, 1.5, 0.0]), np.array([GOAL_IN_WALL]))
    summary = run_spec(nav, spec, 0).summary
    assert summary.outcome == "error" and "goal 0 (6.40, 1.50, 0.00) is in collision" in \
        summary.message


def test_nearest_free_moves_a_goal_in_collision_and_says_so():
    sim = sim_config(map_known=True, time_limit_s=0.3)
    nav, _ = scripted_nav([0.0, 0.0], sim=sim)
    rec = nav.run(GRID, [1.0, 1.5, 0.0], [GOAL_IN_WALL])
    moved = rec.goals[0]
    assert rec.summary.events[0] == {
        "t_s": 0.0, "until_s": 0.0,
        "event": "goal 0 (6.40, 1.50, 0.00) is in collision (footprint clearance -0.20 m); "
                 "nearest_free moved it to (5.93, 1.50, 0.00)"}
    collides, clearance = CollisionChecker(GRID, ROBOT, 0.6).check(moved)
    assert not collides and clearance >= sim.moved_goal_clearance_m + 0.18  # circles' overshoot
    assert moved[2] == 0.0 and np.hypot(*(moved[:2] - GOAL_IN_WALL[:2])) <= 0.5
    # Nothing free enough within the radius: still an input error, naming the radius.
    nav.planner_cfg = PlannerConfig(nearest_free_radius_m=0.1)
    with pytest.raises(ConfigError, match=r"goal 0 .*clearance < -0\.10 m.*nearest_free_radius_m"):
        nav.run(GRID, [1.0, 1.5, 0.0], [GOAL_IN_WALL])


def test_person_walking_into_the_stopped_chair_is_no_collision():
    person = PedestrianConfig(route=[[5.0, 1.5], [0.5, 1.5]], speed=1.0, radius=0.25)
    sim = sim_config(map_known=True, time_limit_s=8.0, people=[person])
    nav, _ = scripted_nav([0.0, 0.0], sim=sim)
    rec = nav.run(GRID, [1.5, 1.5, 0.0], [[5.0, 1.5, 0.0]])
    assert rec.summary.outcome == "timeout"
    assert any("walked into" in e for _, e in rec.events)
    # The summary says so too, once per contact (not once per step of it).
    contacts = [e for e in rec.summary.events if "walked into" in e["event"]]
    assert len(contacts) == 1 and contacts[0]["until_s"] > contacts[0]["t_s"], contacts
    assert rec.people_xy.shape == (rec.steps, 1, 2)


def test_driving_into_a_person_is_a_collision():
    person = PedestrianConfig(route=[[6.0, 1.5], [0.5, 1.5]], speed=0.8, radius=0.25)
    sim = sim_config(map_known=True, time_limit_s=10.0, people=[person])
    nav, _ = scripted_nav([0.4, 0.0], sim=sim)
    s = nav.run(GRID, [1.0, 1.5, 0.0], [[5.0, 1.5, 0.0]]).summary
    assert s.outcome == "collision" and "person" in s.message


# ----------------------------------------------------------------------------- with the MPC
@pytest.fixture(scope="module")
def mpc_nav():
    sim = sim_config(map_known=False, time_limit_s=60.0)
    return Navigator(ROBOT, sim, PlannerConfig(), FAST_MPC)


def test_unknown_map_mapping_and_goal_sequence(mpc_nav):
    d = room()
    d[50:59, 60:70] = 100  # a box against the north wall, beside the route
    grid = OccupancyGrid(d, RES)
    rec = mpc_nav.run(grid, [0.8, 1.2, 0.0], [[3.0, 1.2, 0.0], [5.6, 1.2, 0.0]], seed=1)
    s = rec.summary
    assert s.outcome == "reached", s.message
    assert s.goals_reached == 2 and s.min_clearance_m > 0
    assert rec.goal_index[0] == 0 and rec.goal_index[-1] == 2
    known = rec.known_map.data
    # Mapping started from nothing: the unseen inside of the box stays unknown.
    assert np.all(known[52:58, 62:68] == -1)
    # Precision: mapped obstacles lie within one cell of a true obstacle.
    from scipy import ndimage

    near_true = ndimage.binary_dilation(d == 100, iterations=1)
    mapped = known == 100
    assert mapped.sum() > 200
    assert (mapped & near_true).sum() / mapped.sum() > 0.97
    # Recall on the box's visible south face (row 50, the face the chair drove along).
    assert (known[49:52, 60:70] == 100).any(axis=0).mean() > 0.9
    # Free space the chair drove through is mapped free.
    rc = grid.world_to_cell(rec.pose_true[:, :2])
    assert np.all(known[rc[:, 0], rc[:, 1]] == 0)


def test_walled_off_goal_ends_in_safe_stop_not_collision(mpc_nav):
    d = room()
    d[:, 80:83] = 100  # a wall across the whole room at x = 4.0..4.15
    grid = OccupancyGrid(d, RES)
    rec = mpc_nav.run(grid, [0.8, 1.5, 0.0], [[5.6, 1.5, 0.0]], seed=2)
    s = rec.summary
    assert s.outcome == "safe_stop", s.message
    assert "no path" in s.message
    assert s.min_clearance_m > 0
    # It stopped in front of the wall, never beyond it.
    assert rec.pose_true[:, 0].max() < 4.0 - ROBOT.footprint_x_max


def test_goal_in_a_wall_moved_by_nearest_free_is_reached(mpc_nav):
    rec = mpc_nav.run(GRID, [4.4, 1.5, 0.0], [GOAL_IN_WALL], seed=0, time_limit_s=30.0)
    s = rec.summary
    assert s.outcome == "reached", s.message
    assert "nearest_free moved it to (5.93, 1.50, 0.00)" in s.events[0]["event"]
    assert s.goal_position_error_m < 0.1 and s.min_clearance_m > 0


def test_start_noise_is_seeded_and_collision_free():
    sim = sim_config(map_known=True, time_limit_s=0.3, start_noise_xy=0.3, start_noise_theta=0.5)
    nav, _ = scripted_nav([0.0, 0.0], sim=sim)
    start = [0.6, 1.5, 0.0]  # 0.35 m from the west wall: many draws would collide
    starts = [nav.run(GRID, start, [[5.0, 1.5, 0.0]], seed=s).start for s in (0, 0, 1, 2, 3)]
    np.testing.assert_array_equal(starts[0], starts[1])
    assert len({tuple(s) for s in starts}) == 4
    checker = CollisionChecker(GRID, ROBOT, 0.6)
    assert not any(checker.check(s)[0] for s in starts)


def test_goal_facing_out_of_a_dead_end_bay_is_reached_by_reversing_in(mpc_nav):
    # A 1 m bay (the chair needs 1.57 m to turn in place) whose goal faces back into the room:
    # the planner's heading-aware approach turns in the room and backs in.
    d = np.zeros((80, 120), np.int8)
    d[0, :] = d[-1, :] = d[:, 0] = d[:, -1] = 100
    d[:, 80:] = 100
    d[30:50, 80:119] = 0
    grid = OccupancyGrid(d, RES)
    rec = mpc_nav.run(grid, [1.5, 2.0, 0.0], [[5.2, 2.0, np.pi]], seed=0, time_limit_s=100.0)
    s = rec.summary
    assert s.outcome == "reached", s.message
    assert s.min_clearance_m > 0
    assert any("heading-aware approach" in e for _, e in rec.events)
    assert rec.velocity_true[:, 0].min() < -0.1  # it drove backwards
    in_bay = rec.pose_true[:, 0] > 4.0 + ROBOT.footprint_x_max
    assert np.all(np.cos(rec.pose_true[in_bay, 2] - np.pi) > 0.9)  # facing out while inside


# ----------------------------------------------------------------------------- goals, replans
THREE_GOALS = np.array([[2.0, 1.5, 0.0], [4.0, 1.5, 0.0], [6.0, 1.5, np.pi]])


def test_goal_advance_starts_a_fresh_pursuit():
    seq = GoalSequence.start(THREE_GOALS, 0.0, np.array([1.0, 1.5, 0.0]))
    p = seq.pursuit
    assert seq.index == 0 and p.need_plan and p.path is None
    np.testing.assert_array_equal(seq.target, THREE_GOALS[0])
    # Everything a goal accumulates: a (moved) goal, a manoeuvre kept, a failed plan's timer,
    # a recovery, a hold.
    p.goal, p.approach_active, p.keeping, p.need_plan = np.array([1.9, 1.4, 0.0]), True, True, False
    p.clear_path(3.0, "blocked")
    p.recoveries, p.hold_since = 1, 3.5
    pose = np.array([1.95, 1.5, 0.1])
    assert seq.advance(4.0, pose)
    q = seq.pursuit
    assert q is not p and seq.index == 1 and seq.skipped == [] and seq.reached == 1
    # no_path_since is reset on reaching a goal too (the old loop reset it only on a skip).
    assert q.no_path_since is None and q.no_path_msg == "" and q.recoveries == 0
    assert q.need_plan and q.path is None and q.path_poses is None
    assert not q.approach_active and not q.keeping and q.hold_since is None
    np.testing.assert_array_equal(q.goal, THREE_GOALS[1])
    assert q.progress_ref[0] == 4.0 and q.progress_ref[1] is not pose  # the stall watchdog restarts
    np.testing.assert_array_equal(q.progress_ref[1], pose)


def test_goal_skip_and_the_end_of_the_sequence():
    seq = GoalSequence.start(THREE_GOALS, 0.0, np.zeros(3))
    assert seq.advance(1.0, np.zeros(3), skip=True) and seq.skipped == [0] and seq.reached == 0
    assert seq.has_next and seq.advance(2.0, np.zeros(3))
    last = seq.pursuit
    assert not seq.has_next and not seq.finished
    assert not seq.advance(3.0, np.zeros(3))  # the last goal reached: nothing left to pursue
    assert seq.finished and seq.index == 3 and seq.reached == 2 and seq.pursuit is last


def test_adopting_a_path_stops_the_no_path_timer():
    seq = GoalSequence.start(THREE_GOALS, 0.0, np.zeros(3))
    p = seq.pursuit
    p.clear_path(1.0, "no route")
    p.clear_path(2.0, "still none")  # the timer runs from the first failure
    assert p.no_path_since == 1.0 and p.no_path_msg == "still none"

    class Path:
        poses = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]

    p.keeping = True
    p.adopt(Path())
    assert p.no_path_since is None and not p.keeping and p.path_poses.shape == (2, 3)


POLICY = ReplanPolicy(period_s=2.0, min_interval_s=0.5)


@pytest.mark.parametrize("t, flags, reason", [
    (0.0, {}, "due"),  # never planned (last_plan_t = -inf)
    (1.0, dict(needed=True), "needed"),  # a new goal or a re-sent one: at once
    (3.0, {}, "due"),
    (3.0, dict(on_manoeuvre=True), ""),  # a manoeuvre is not replanned on the clock...
    (3.0, dict(on_manoeuvre=True, blocked=True), "blocked"),  # ...only when blocked
    (1.6, dict(blocked=True), "blocked"),
    (1.6, dict(requested=True), "requested"),
    (1.6, {}, ""),  # neither due nor asked for
    (1.3, dict(blocked=True, requested=True), ""),  # rate limit: 0.3 s < min_interval_s
    (1.3, dict(needed=True, on_manoeuvre=True), "needed"),
])
def test_replan_policy(t, flags, reason):
    last = -np.inf if t == 0.0 else 1.0
    kw = dict(needed=False, blocked=False, requested=False, on_manoeuvre=False) | flags
    assert POLICY.reason(t, last, **kw) == reason


def test_replan_policy_holds_a_passage_manoeuvre_being_driven():
    from jaxwheel.planning.path import Path, driven_manoeuvre

    # A path along x whose poses 10-30 are a narrow-passage manoeuvre (e.g. through a door).
    poses = np.stack([np.linspace(0.0, 4.0, 41), np.zeros(41), np.zeros(41)], 1)
    path = Path(poses=poses, cost=4.0, cells=np.zeros((2, 2), int), passages=((10, 30),))

    def reason(x, **flags):
        on = bool(driven_manoeuvre(path, (x, 0.02, 0.0)))
        kw = dict(needed=False, blocked=False, requested=False) | flags
        return POLICY.reason(3.0, 1.0, on_manoeuvre=on, **kw)

    assert reason(0.5) == "due"  # before the passage: on the clock
    assert reason(2.0) == ""  # in it: kept...
    assert reason(2.0, blocked=True) == "blocked"  # ...until blocked ahead
    assert reason(3.5) == "due"  # left behind: on the clock again


def test_replan_policy_from_sim():
    sim = sim_config(replan_period_s=3.0, min_replan_interval_s=0.25, replan_on_blocked=False)
    assert ReplanPolicy.from_sim(sim) == ReplanPolicy(3.0, 0.25, on_blocked=False)


def test_a_goal_reached_without_a_path_gives_the_next_goal_its_own_no_path_timeout():
    # The chair starts on goal 0 and holds it for 1 s while no plan is found; goal 1 cannot be
    # planned either. Its no_path_timeout_s (5 s) runs from its own first plan at t = 1 s.
    sim = sim_config(map_known=True, time_limit_s=6.5)
    nav, _ = scripted_nav([0.0, 0.0], sim=sim)
    nav._plan = lambda *args: (None, "no route")
    goals = [[1.0, 1.5, 0.0], [3.0, 1.5, 0.0], [5.0, 1.5, 0.0]]
    rec = nav.run(GRID, [1.0, 1.5, 0.0], goals, goal_tolerance=GoalToleranceConfig(hold_s=1.0))
    (t_reached, reached), (t_skipped, skipped) = rec.events[:2]
    assert reached == "goal 0 reached" and t_reached == pytest.approx(1.0)
    assert skipped == "goal 1 skipped: no path to goal 1: no route"
    assert t_skipped == pytest.approx(1.0 + sim.no_path_timeout_s)  # not 5 s: from goal 0's plan
    s = rec.summary
    assert s.outcome == "timeout" and s.goals_skipped == [1] and s.goals_reached == 1
