"""Mapping + A* replanning in a child process, so its Python and C work never holds the control
process's GIL (a planner thread preempted while holding it would stall the control loop).

The bridge sends ``PlanRequest`` objects over a pipe and receives ``PlanReply`` objects; the
child owns the occupancy mapper. Plain numpy arrays cross the pipe (pickled, ~0.2 MB per reply
for a 240 x 240 map at 2 Hz).

Start-up: the child is spawned before the bridge imports JAX and loads the artifact, so its
imports run in parallel. A request for a new goal (``plan_first``) is answered with the plan on
the current map *before* its scans are inserted (the first insertion compiles the mapper's
update, ~0.4 s, which then stays off the path to the first command). After its first reply the
child sets all its threads to ``nice`` (it starts with the bridge's start-up priority) so that
the bridge's control loop wins the CPU.

Localisation (``bridge.localization``, issue 20 item 5): scans that carry a
:class:`LocalizeFrame` are registered by the simulator's KISS-ICP localiser
(:mod:`jaxwheel.sim.localization`) with the chair's odometry as the guess, then mapped at the
estimated pose; requests with ``plan=False`` do only that, at the sensor rate. Every reply
carries the REP-105 ``map -> odom`` correction (:class:`LocalizationReport`); poses, paths and
the map are in the map frame, which starts equal to odom.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import sys
import time
import traceback
from typing import NamedTuple

import numpy as np


class PlanRequest(NamedTuple):
    seq: int  # goal sequence number (echoed)
    goal: np.ndarray | None  # (3,) or None: map only
    pose: np.ndarray  # (3,) current odometry pose (odom frame)
    # [(ranges (B,), angles (B,), range_min, range_max, sensor_pose (3,) in odom, frame)];
    # frame: None (map at the odometry pose) or a LocalizeFrame (localise on it first)
    scans: list
    plan_first: bool  # a new goal: plan on the current map before inserting the scans
    plan: bool = True  # False: map + localise the scans only (the sensor rate; no SDF, no A*)
    with_map: bool = False  # the reply carries the occupancy grid (ROS 2's /map)


class LocalizeFrame(NamedTuple):
    """What KISS-ICP registers: a cloud (LiDAR frame, NaN rows allowed) or None (the scan's
    own beams lifted to 3-D points), the LiDAR in base_link, the arrival time (monotonic) and
    the chair's odometry pose (odom -> base_link) then."""

    points: np.ndarray | None  # (N, 3) float32
    lidar_to_base: np.ndarray  # (4, 4)
    time: float
    odom_pose: np.ndarray  # (3,)


class LocalizationReport(NamedTuple):
    """The localiser's state after a request: REP-105 ``map -> odom`` (x, y, theta), its event
    texts since the last report, why localisation is lost now ("" = it is not), counts and the
    time of each registration (ms)."""

    map_to_odom: np.ndarray
    events: tuple
    lost: str
    frames: int
    rejected: int
    ms: tuple


class ManoeuvreKeeper:
    """Replanning with the planner's manoeuvres, as the simulator does.

    A manoeuvre being driven, the heading-aware final approach (reverse arcs and in-place turns
    to arrive facing the goal heading) or one through a narrow passage (the footprint-aware
    search's, jaxwheel.planning.passages), is not replanned on the clock: each replan starts
    from a different pose and may pick a different manoeuvre, and the chair would dither. It is
    replanned (the approach committed, see ``jaxwheel.planning.plan``) only when a newly mapped
    obstacle lies within the inscribed radius of its next ``blocked_check_m``; a passage's
    manoeuvre once the chair has left it (``jaxwheel.planning.path.driven_manoeuvre``, the
    simulator's rule). A new goal (sequence number) always plans afresh.
    """

    def __init__(self, robot, planner_cfg, blocked_check_m: float,
                 moved_goal_clearance_m: float = 0.10) -> None:
        from jaxwheel.robot import inscribed_radius

        self.robot = robot
        self.goal_check = GoalCheck(robot, planner_cfg, moved_goal_clearance_m)
        self.planner_cfg = planner_cfg
        self.blocked_check_m = float(blocked_check_m)
        self.inscribed = float(inscribed_radius(robot))
        self.seq: int | None = None
        self.path = None  # the jaxwheel.planning Path being driven

    def driving(self, seq: int, pose) -> str:
        """The manoeuvre of the current path the chair at ``pose`` drives for goal ``seq``:
        "approach", "passage" or "" (none)."""
        from jaxwheel.planning.path import driven_manoeuvre

        if self.path is None or self.seq != seq:
            return ""
        return driven_manoeuvre(self.path, pose)

    def on_manoeuvre(self, seq: int, pose) -> bool:
        return bool(self.driving(seq, pose))

    def blocked(self, pose, sdf_values, grid) -> bool:
        """An obstacle within the inscribed radius of the current path ahead of ``pose``."""
        from jaxwheel.planning.path import blocked_ahead

        return blocked_ahead(self.path.poses, pose, sdf_values, grid, self.inscribed,
                             self.blocked_check_m)

    def plan(self, seq: int, grid, sdf_values, pose, goal):
        """The path to drive (a jaxwheel.planning Path) on the occupancy ``grid`` whose signed
        distance field is ``sdf_values``; raises NoPathError."""
        from jaxwheel.maps.costmap import inflate_costmap
        from jaxwheel.planning import plan

        driving = self.driving(seq, pose)
        if driving and not self.blocked(pose, sdf_values, grid):
            return self.path
        costmap = inflate_costmap(grid, self.robot, self.planner_cfg.costmap)
        # Cells never observed (-1) give no passability verdict, as in the simulator.
        self.path = plan(costmap, pose, goal, self.planner_cfg, robot=self.robot,
                         approach_committed=driving == "approach",
                         unknown=np.asarray(grid.data) < 0)
        self.seq = seq
        return self.path


class PlanReply(NamedTuple):
    seq: int
    path: np.ndarray | None  # (M, 3) or None (map frame)
    sdf_values: np.ndarray | None  # (H, W) float32 metres; None: a map-only request
    error: str  # "" or why there is no path
    plan_ms: float
    goal: np.ndarray | None = None  # (3,) where the path ends, if not the requested goal
    goal_note: str = ""  # why the goal was moved or refused ("" = neither)
    goal_refused: bool = False  # the goal is in collision and was not moved
    localization: LocalizationReport | None = None  # None: no frame localised yet
    occupancy: np.ndarray | None = None  # (H, W) int8 (-1 unknown, 0..100) if asked for


class GoalRefused(Exception):
    """The goal's footprint collides on the map and nearest_free did not move it."""


# Clearance window of the collision checker (as sim.clearance_window_m): only whether the
# footprint collides is used here, the clearance kept comes from the covering circles.
CLEARANCE_WINDOW_M = 0.6


class GoalCheck:
    """A goal whose footprint collides on the current map is moved (the planner's
    ``start_goal_policy`` nearest_free) to the nearest pose whose covering circles keep
    ``clearance_m``, or refused: the simulator's rule (:func:`jaxwheel.sim.endpoints.free_goals`)
    on the bridge's map, checked at every plan since the map grows."""

    def __init__(self, robot, planner_cfg, clearance_m: float) -> None:
        self.robot, self.planner_cfg, self.clearance_m = robot, planner_cfg, float(clearance_m)

    def resolve(self, grid, goal: np.ndarray) -> tuple[np.ndarray, str]:
        """(the goal to plan for, "" or how it was moved); raises :class:`GoalRefused`."""
        if not grid.occupied_mask(50).any():
            # Nothing mapped yet (the first plan without a prior map): nothing to collide with,
            # and the simulator's modules (importing jaxwheel.sim: ~0.4 s) stay off the path to
            # the first command.
            return goal, ""
        from jaxwheel.errors import ConfigError
        from jaxwheel.sim.collision import CollisionChecker
        from jaxwheel.sim.endpoints import free_goals

        cfg = self.planner_cfg
        checker = CollisionChecker(grid, self.robot, CLEARANCE_WINDOW_M)
        try:
            goals, notes = free_goals(goal[None], checker, grid, self.robot, cfg.start_goal_policy,
                                      cfg.nearest_free_radius_m, self.clearance_m)
        except ConfigError as exc:
            raise GoalRefused(_the_goal(str(exc)).replace("sim.moved_goal_clearance_m",
                                                          "moved_goal_clearance_m")) from None
        return goals[0], _the_goal(notes[0]) if notes else ""


def _the_goal(text: str) -> str:
    return text.replace("goal 0 ", "the goal ", 1)  # free_goals numbers a sequence of goals


def _path_end(path: np.ndarray, goal: np.ndarray, note: str, resolution: float
              ) -> tuple[np.ndarray | None, str]:
    """(where the path ends if that is not ``goal``, the note): A* itself moves a goal off an
    impassable costmap cell (its nearest_free)."""
    if math.dist(path[-1, :2], goal[:2]) <= 0.5 * resolution:
        return (goal if note else None), note
    end = np.array([path[-1, 0], path[-1, 1], goal[2]])
    moved = (f"the planner moved the goal to ({end[0]:.2f}, {end[1]:.2f}) (off an impassable "
             "costmap cell)")
    return end, f"{note}; {moved}" if note else moved


class _Maps:
    """The child's occupancy map: the mapper's scans over the prior map, if any."""

    def __init__(self, geometry, prior_data) -> None:
        from jaxwheel.maps.config import MapperConfig
        from jaxwheel.maps.mapper import OccupancyMapper

        self.geometry = geometry
        self.mapper = OccupancyMapper(geometry, MapperConfig())
        self.prior_data = prior_data  # (H, W) occupancy or None

    def grid(self):
        from jaxwheel.maps.grid import OccupancyGrid

        grid = self.mapper.grid()
        if self.prior_data is not None:
            data = np.where(grid.data < 0, self.prior_data, np.maximum(grid.data, self.prior_data))
            grid = OccupancyGrid(data, grid.resolution, grid.origin)
        return grid

    def insert(self, scans, localization: _Localization | None = None) -> None:
        """Each scan at its sensor pose in the map frame: localised first when it carries a
        frame (``map -> odom`` ∘ its odom pose), else at the odometry pose."""
        for ranges, angles, rmin, rmax, sensor, frame in scans:
            if frame is not None and localization is not None:
                localization.correct(frame, ranges, angles, rmin, rmax)
            if localization is not None:
                sensor = localization.to_map(sensor)
            self.mapper.range_min, self.mapper.range_max = float(rmin), float(rmax)
            self.mapper.update(ranges, sensor, angles)


class _OdomPose:
    """The chair's odometry as the Localizer reads it (``pose``: odom -> base_link), set from
    each frame's request."""

    pose = np.zeros(3)


class _Localization:
    """The simulator's :class:`jaxwheel.sim.localization.Localizer` (KISS-ICP, its fallback to
    odometry and its loss verdict) on the bridge's odometry: one map for the whole run."""

    def __init__(self, fields: dict, robot) -> None:
        from jaxwheel.sim.localization import Localizer, LocalizerConfig, footprint_box

        cfg = LocalizerConfig(**fields)
        self.localizer = Localizer(cfg, footprint_box(robot, cfg.self_filter_margin_m))
        self.odom = _OdomPose()
        self.started = False
        self.events: list[str] = []
        self.ms: list[float] = []

    def correct(self, frame: LocalizeFrame, ranges, angles, rmin, rmax) -> None:
        from jaxwheel.sim.localization import planar_scan_points

        loc, start = self.localizer, time.perf_counter()
        self.odom.pose = np.asarray(frame.odom_pose, float)
        if not self.started:  # KISS-ICP's map starts at the first frame
            loc.follow(self.odom)
            self.started = True
        points = frame.points if frame.points is not None else planar_scan_points(
            ranges, angles, float(rmin), float(rmax))
        _, event = loc.correct(frame.time, points, np.asarray(frame.lidar_to_base, float))
        if loc.fallback_since is None:
            loc.lost = ""  # registering again: a later run of rejected frames is judged afresh
        if event:
            self.events.append(event)
        self.ms.append(1e3 * (time.perf_counter() - start))

    def to_map(self, pose_odom) -> np.ndarray:
        """A pose in the odom frame -> the map frame (``map -> odom`` ∘ pose)."""
        from jaxwheel.sim.localization import se2_compose

        if not self.started:
            return np.asarray(pose_odom, float)
        return se2_compose(self.localizer.map_to_odom, np.asarray(pose_odom, float))

    def report(self) -> LocalizationReport | None:
        """The state for the parent (events and times since the last report), None before the
        first frame."""
        if not self.started:
            return None
        loc = self.localizer
        out = LocalizationReport(loc.map_to_odom.copy(), tuple(self.events),
                                 loc.lost if loc.fallback_since is not None else "",
                                 loc.frames, loc.rejected, tuple(self.ms))
        self.events, self.ms = [], []
        return out


def _load_prior(prior_yaml: str, geometry) -> tuple[np.ndarray | None, str]:
    """(the prior map's occupancy or None, "" or the error for the parent)."""
    if not prior_yaml:
        return None, ""
    from jaxwheel.maps.io import load_map

    try:
        prior = load_map(prior_yaml)
    except Exception as exc:  # noqa: BLE001 - MapError and friends: tell the parent
        return None, f"error: {exc}"
    if prior.shape != tuple(geometry.shape):
        return None, (f"error: map.prior_map_yaml {prior_yaml}: {prior.shape} cells, the bridge "
                      f"map is {tuple(geometry.shape)} (map.width_m / height_m / resolution)")
    return prior.data, ""


def _keeper(planner_node) -> ManoeuvreKeeper:
    """The planner (robot parameters, planner config, ``blocked_check_m``) from the parent's
    config nodes (None: the schema defaults)."""
    from jaxwheel.bridge.config import schema_object
    from jaxwheel.planning.config import PlannerConfig
    from jaxwheel.robot import WheelchairParams

    robot_node, planner_cfg_node, blocked_check_m, moved_goal_clearance_m = planner_node
    robot = schema_object(WheelchairParams, robot_node, "robot") if robot_node \
        else WheelchairParams()
    planner_cfg = schema_object(PlannerConfig, planner_cfg_node, "planner") if planner_cfg_node \
        else PlannerConfig()
    return ManoeuvreKeeper(robot, planner_cfg, blocked_check_m, moved_goal_clearance_m)


def _answer(req: PlanRequest, maps: _Maps, keeper: ManoeuvreKeeper,
            localization: _Localization | None = None) -> PlanReply:
    """The reply to one request (a crash is reported in it, never raised)."""
    from jaxwheel.maps.sdf import signed_distance_field
    from jaxwheel.planning import NoPathError

    start = time.perf_counter()
    try:
        if not req.plan_first:
            maps.insert(req.scans, localization)
        report = localization.report() if localization is not None else None
        if not req.plan:
            return PlanReply(req.seq, None, None, "", 1e3 * (time.perf_counter() - start),
                             localization=report)
        grid = maps.grid()
        path, error, goal, note, refused = None, "", None, "", False
        sdf_values = np.asarray(signed_distance_field(grid).values, np.float32)
        if req.goal is not None:
            try:
                pose = np.asarray(req.pose, float)
                if localization is not None:  # the estimated pose: the map frame's
                    pose = localization.to_map(pose)
                goal, note = keeper.goal_check.resolve(grid, np.asarray(req.goal, float))
                path = np.asarray(keeper.plan(req.seq, grid, sdf_values, pose, goal).poses)
                goal, note = _path_end(path, goal, note, float(grid.resolution))
            except GoalRefused as exc:
                goal, error, note, refused = None, f"goal refused: {exc}", str(exc), True
            except NoPathError as exc:
                goal, error = None, str(exc)
        return PlanReply(req.seq, path, sdf_values, error, 1e3 * (time.perf_counter() - start),
                         goal, note, refused, report,
                         np.asarray(grid.data, np.int8) if req.with_map else None)
    except Exception:  # noqa: BLE001 - report, keep serving
        return PlanReply(req.seq, None, np.zeros(maps.geometry.shape, np.float32),
                         "planner crashed: " + traceback.format_exc(limit=3), math.nan)


def _serve(conn, maps: _Maps, keeper: ManoeuvreKeeper, nice: int | None,
           localization: _Localization | None = None) -> None:
    """Exactly one reply per request, until the parent sends None or goes away."""
    from jaxwheel.bridge.priorities import renice_threads

    niced = nice is None
    while True:
        try:
            req = conn.recv()
        except EOFError:
            return
        if req is None:
            return
        conn.send(_answer(req, maps, keeper, localization))
        if req.plan_first:  # after the reply: the bridge can move on this plan meanwhile
            try:
                maps.insert(req.scans, localization)
            except Exception:  # noqa: BLE001 - the next request reports a broken mapper
                print("planner: scan insertion failed:\n" + traceback.format_exc(limit=3),
                      file=sys.stderr, flush=True)
        if not niced:  # start-up is over: yield the CPU to the control loop from now on
            niced = True
            try:
                renice_threads(nice)  # all threads: JAX's compute threads run the mapper
            except OSError:
                pass


def _worker(conn, geometry, prior_yaml, planner_node, xla_threads: int, nice: int | None = None,
            localization_fields: dict | None = None) -> None:
    """The child process: set up, say "ready" (or the error), serve. ``localization_fields``:
    LocalizerConfig's keyword arguments (None: map at the odometry pose)."""
    from jaxwheel.config import set_thread_env

    set_thread_env(xla_threads)  # before anything imports JAX
    # All imports before "ready" (the SDF's and the planner's included): none on the first plan.
    import jaxwheel.maps.sdf  # noqa: F401
    import jaxwheel.planning  # noqa: F401
    from jaxwheel.maps.grid import GridGeometry

    if not isinstance(geometry, GridGeometry):  # (resolution, origin, shape): no JAX in the parent
        geometry = GridGeometry(*geometry)
    keeper = _keeper(planner_node)
    try:  # (imports KISS-ICP, ~1 s, while the bridge loads its artifact)
        localization = None if localization_fields is None else _Localization(
            localization_fields, keeper.robot)
    except Exception as exc:  # noqa: BLE001 - a bad value or a missing library: tell the parent
        conn.send(f"error: localization: {exc}")
        return
    maps = _Maps(geometry, None)
    prior_data, error = _load_prior(prior_yaml, geometry)
    if error:
        conn.send(error)
        return
    maps.prior_data = prior_data
    if prior_data is not None:  # the first goal check has obstacles: import it while starting
        import jaxwheel.sim.endpoints  # noqa: F401
    conn.send("ready")
    _serve(conn, maps, keeper, nice, localization)


class PlannerProcess:
    """The child process and its pipe. ``geometry``: a GridGeometry or its (resolution, origin,
    shape); :meth:`send` a request, :meth:`poll_reply` for the answer."""

    def __init__(self, geometry, prior_yaml, robot_node, planner_node, xla_threads: int,
                 nice: int | None = None, blocked_check_m: float = 4.0,
                 moved_goal_clearance_m: float = 0.10, localization_fields: dict | None = None
                 ) -> None:
        ctx = mp.get_context("spawn")  # no fork of a process with threads and JAX
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker, name="jaxwheel-planner", daemon=True,
                                args=(child, geometry, prior_yaml,
                                      (robot_node, planner_node, blocked_check_m,
                                       moved_goal_clearance_m),
                                      xla_threads, nice, localization_fields))
        self.proc.start()
        child.close()
        self.ready = False

        self.pending = False

    def wait_ready(self, timeout: float) -> str:
        """"" when ready, else the reason (an error from the child, or "starting")."""
        if not self.ready:
            try:
                if not self.conn.poll(timeout):
                    return "starting"
                msg = self.conn.recv()
            except (EOFError, OSError):
                return "planner process died"
            if msg != "ready":
                return str(msg)
            self.ready = True
        return ""

    def send(self, req: PlanRequest) -> None:
        self.conn.send(req)
        self.pending = True

    def poll_reply(self, timeout: float) -> PlanReply | None:
        """The reply to the last request, or None if not there yet; raises EOFError if dead."""
        if not self.conn.poll(timeout):
            return None
        self.pending = False
        return self.conn.recv()

    def close(self) -> None:
        try:
            self.conn.send(None)
        except (BrokenPipeError, OSError):
            pass
        self.proc.join(timeout=3)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join(timeout=3)
