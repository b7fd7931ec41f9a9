"""The stages of one control period of the closed loop, on an :class:`EpisodeState`.

``EpisodeLoop.step(state)`` is one period (after brax's ``step(state) -> state``; each stage is a
node of the period's sequence, as in Nav2's behaviour trees):

- :meth:`~EpisodeLoop.outcome`: collision, people, goal test (then the next goal), time limit, on
  the *true* pose;
- :meth:`~EpisodeLoop.sense`: the LiDAR scan of the true map (people occlude it);
- :meth:`~EpisodeLoop.localize`: ``sim.localization=lidar``: KISS-ICP on the cloud corrects
  the estimated pose (wheel odometry between frames, in the physics stage);
- :meth:`~EpisodeLoop.map`: the scan fused into the known map at the *estimated* pose, the
  local SDF;
- :meth:`~EpisodeLoop.replan`: A* when the :class:`ReplanPolicy` says so;
- :meth:`~EpisodeLoop.control`: the controller's command, its safe stops answered;
- :meth:`~EpisodeLoop.give_up`: no path, no recovery or no progress: skip the goal or stop;
- :meth:`~EpisodeLoop.physics`: the chair moves for one period.

The stages change ``state`` in place and append to the episode's :class:`EpisodeLog`; the
episode's constants (config, compiled functions, random keys) live in the loop.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from jaxwheel.control.interface import STATUS_ARRIVED, STATUS_STOPPED, ControlInput, ControlOutput
from jaxwheel.maps.grid import OccupancyGrid
from jaxwheel.sim.collision import disc_clearance
from jaxwheel.sim.config import GoalToleranceConfig, SimConfig
from jaxwheel.sim.goals import GoalSequence
from jaxwheel.sim.outcomes import at_goal
from jaxwheel.sim.record import (
    OUTCOME_COLLISION,
    OUTCOME_REACHED,
    OUTCOME_SAFE_STOP,
    OUTCOME_TIMEOUT,
    EpisodeLog,
    PlanSnapshot,
)


class StageClock:
    """Wall time per stage of the navigation loop (summary ``stage_ms``), counted after the
    first control step (whose time is mostly compilation)."""

    STAGES = ("scan", "mapping", "sdf", "planning", "controller", "physics")

    def __init__(self, extra: tuple[str, ...] = ()) -> None:
        self.total = dict.fromkeys(self.STAGES + tuple(extra), 0.0)  # extra: "localization"
        self.counting = False
        self._t = 0.0

    def start(self) -> None:
        self._t = time.perf_counter()

    def stop(self, stage: str) -> None:
        if self.counting:
            self.total[stage] += time.perf_counter() - self._t

    def per_step_ms(self, steady_wall_s: float, steps: int) -> dict[str, float]:
        if steps <= 0:
            return {}
        out = {k: 1e3 * v / steps for k, v in self.total.items()}
        out["other"] = max(1e3 * steady_wall_s / steps - sum(out.values()), 0.0)
        return out


@dataclass(frozen=True)
class ReplanPolicy:
    """When the replan stage asks A* for a new path (``sim.replan_*``), in this order:

    - ``needed``: a new goal, or a controller safe stop that re-sends the goal: always;
    - ``due``: every ``period_s``, except while a manoeuvre is driven, the final approach or one
      through a narrow passage (each replan starts from a different pose and may pick a
      different manoeuvre: the chair would dither; jaxwheel.planning.path.driven_manoeuvre);
    - ``blocked`` (a newly seen obstacle on the path ahead, checked when ``on_blocked``) or
      ``requested`` by the controller: at most every ``min_interval_s`` (a path that cannot avoid
      a fresh obstacle would otherwise be replanned every step).
    """

    period_s: float
    min_interval_s: float
    on_blocked: bool = True

    @classmethod
    def from_sim(cls, sim: SimConfig) -> ReplanPolicy:
        return cls(sim.replan_period_s, sim.min_replan_interval_s, sim.replan_on_blocked)

    def reason(self, t: float, last_plan_t: float, *, needed: bool, blocked: bool,
               requested: bool, on_manoeuvre: bool) -> str:
        """Why to plan at time ``t`` ("needed", "due", "blocked", "requested"), "" for not."""
        since = t - last_plan_t
        if needed:
            return "needed"
        if not on_manoeuvre and since >= self.period_s - 1e-9:
            return "due"
        if since >= self.min_interval_s - 1e-9:
            if blocked:
                return "blocked"
            if requested:
                return "requested"
        return ""


@dataclass
class EpisodeState:
    """What changes from one control period to the next."""

    chair: Any  # jaxwheel.sim.chair.ChairState (true pose, drive, odometry)
    goals: GoalSequence
    pose_est: np.ndarray  # odometry's pose estimate (what the controller sees)
    collides: bool
    clearance: float  # footprint-to-obstacle distance on the true map [m]
    step: int = 0
    t: float = 0.0
    pose_true: np.ndarray | None = None  # the chair's true pose at t
    vel_true: np.ndarray | None = None
    vel_meas: np.ndarray | None = None
    people_xy: np.ndarray | None = None  # (P, 2) people at t, None without people
    # The 3-D LiDAR's latest frame (jaxwheel.sim.helios.CloudFrame; None with the planar scan).
    cloud: Any = None
    min_clear: float = np.inf  # over the episode, people included
    last_plan_t: float = -np.inf
    replans: int = 0
    out: ControlOutput | None = None  # the controller's last output (its replan request)
    status: str = "ok"  # the last controller status
    outcome: str | None = None  # set when the episode ends
    message: str = ""
    first_step_wall_s: float = 0.0
    first_step_cpu_s: float = 0.0

    def __post_init__(self) -> None:
        self.vel_true = np.zeros(2) if self.vel_true is None else self.vel_true
        self.vel_meas = np.zeros(2) if self.vel_meas is None else self.vel_meas


class LocalView(NamedTuple):
    """The known map as the planner and the controller see it this period."""

    known: OccupancyGrid
    sdf: Any  # the controller's SignedDistanceField of the window around the chair
    sdf_values: np.ndarray
    sdf_window: OccupancyGrid


@dataclass
class EpisodeSetup:
    """The constants of one episode (built by ``Navigator.run``)."""

    tol: GoalToleranceConfig
    time_limit_s: float
    crowd: Any  # jaxwheel.sim.people.Crowd or None
    params: Any  # the chair's dynamics parameters
    physics: Any  # (params, state, command, key, step) -> (state, info, collides, clearance)
    chair_key: Any
    scan_key: Any
    window_cells: int  # the controller's SDF window
    keep_scans: bool
    wall0: float  # perf_counter / process_time at the start of the episode
    cpu0: float


class EpisodeLoop:
    """The stages of one episode, run by ``Navigator.run``: ``while state.outcome is None:
    loop.step(state)``."""

    def __init__(self, nav: Any, setup: EpisodeSetup, log: EpisodeLog):
        self.nav = nav
        self.sim: SimConfig = nav.sim
        self.setup = setup
        self.crowd = setup.crowd
        self.log = log
        self.policy = ReplanPolicy.from_sim(nav.sim)
        self.clock = StageClock(("localization",) if nav.localizer is not None else ())

    def step(self, s: EpisodeState) -> EpisodeState:
        """One control period (``s.outcome`` is set when the episode ended in it)."""
        s.t = s.step * self.sim.dt
        s.pose_true = np.asarray(s.chair.pose, dtype=float)
        self.outcome(s)
        if s.outcome is not None:
            self._log(s, np.zeros(2), 0.0, None)
            return s
        ranges = self.sense(s)
        self.localize(s, ranges)
        if s.outcome is not None:  # localisation lost: a safe stop
            self._log(s, np.zeros(2), 0.0, None)
            return s
        view = self.map(s, ranges)
        self.replan(s, view)
        command, stopped = self.control(s, view)
        command = self.give_up(s, command, self._why_give_up(s, stopped))
        # After a skip the new goal has no path yet: that step logs no solve time.
        solve_ms = s.out.solve_ms if s.goals.pursuit.path is not None else np.nan
        self._log(s, command, solve_ms, s.out)
        if s.outcome is None:
            self.physics(s, command)
        return s

    def _log(self, s: EpisodeState, command, solve_ms: float, out: ControlOutput | None) -> None:
        self.log.append_step(s.t, s.pose_true, s.pose_est, command, s.vel_true, s.vel_meas,
                             s.status, s.goals.index, solve_ms, s.clearance, out, s.people_xy)

    # ------------------------------------------------------------------ goals
    def next_goal(self, s: EpisodeState, *, skip: bool = False) -> bool:
        """The goal is reached (or skipped): pursue the next one. False when none is left."""
        if not s.goals.advance(s.t, s.pose_true, skip=skip):
            return False
        self.nav.controller.reset()
        self.path_changed(s)
        return True

    def path_changed(self, s: EpisodeState) -> None:
        """The one place where the controller hears of the path: a new path adopted, the path
        cleared (no plan) or a new goal (no path until its first plan)."""
        poses = s.goals.pursuit.path_poses
        self.nav.controller.set_plan(np.zeros((0, 3)) if poses is None else poses)

    # ------------------------------------------------------------------ outcome
    def outcome(self, s: EpisodeState) -> None:
        """Collision (walls, people), goal reached (then the next goal), time limit."""
        s.min_clear = min(s.min_clear, s.clearance)
        crowd = self.crowd
        s.people_xy = crowd.positions(s.t) if crowd is not None else None
        if s.collides:
            # A 3-D object's contact says which (jaxwheel.sim.objects3d.CombinedCollision).
            what = getattr(getattr(self.nav, "collision", None), "contact", "") or "an occupied cell"
            s.outcome, s.message = OUTCOME_COLLISION, (
                f"footprint touched {what} at ({s.pose_true[0]:.2f}, {s.pose_true[1]:.2f})"
            )
        if s.outcome is None and crowd is not None and len(s.people_xy):
            d = disc_clearance(s.pose_true, self.nav.rect, s.people_xy, crowd.radii)
            if np.any(d <= 0.0):
                if abs(s.vel_true[0]) > self.sim.person_contact_speed or abs(s.vel_true[1]) > 0.05:
                    s.outcome, s.message = OUTCOME_COLLISION, "hit a person"
                else:
                    self.log.events.append((s.t, "a person walked into the stopped chair"))
            s.min_clear = min(s.min_clear, max(float(np.min(d)), 0.0))
        if s.outcome is None:
            self._goal_test(s)
        limit = self.setup.time_limit_s
        if s.outcome is None and s.t >= limit - 1e-9:
            s.outcome, s.message = OUTCOME_TIMEOUT, f"time limit {limit:g} s reached"

    def _goal_test(self, s: EpisodeState) -> None:
        """Within the tolerance for ``tol.hold_s``: the goal is reached."""
        tol = self.setup.tol
        p = s.goals.pursuit
        if not at_goal(s.pose_true, s.vel_true, p.goal, tol):
            p.hold_since = None
            return
        p.hold_since = s.t if p.hold_since is None else p.hold_since
        if s.t - p.hold_since >= tol.hold_s - 1e-9:
            self.log.events.append((s.t, f"goal {s.goals.index} reached"))
            if not self.next_goal(s):
                s.outcome = OUTCOME_REACHED

    # ------------------------------------------------------------------ sense, map
    def sense(self, s: EpisodeState) -> np.ndarray | None:
        """The LiDAR's ranges on the true map (every ``sim.scan_every`` periods, else None)."""
        scanner, clock = self.nav.scanner, self.clock
        if s.step % getattr(scanner, "scan_every", self.sim.scan_every) != 0:
            return None
        clock.start()
        sensor_true = scanner.sensor_pose(s.pose_true)
        if getattr(scanner, "is_3d", False):
            ranges = self._sense_cloud(s)
        else:
            ranges = scanner.scan(self.setup.scan_key, s.step, sensor_true)
        if self.crowd is not None and len(s.people_xy) and not getattr(scanner, "is_3d", False):
            lidar = self.sim.lidar
            ranges = self.crowd.occlude_scan(ranges, scanner.angles, sensor_true, s.people_xy,
                                             lidar.range_max, lidar.range_min)
        clock.stop("scan")
        if self.setup.keep_scans:
            self.log.append_scan(s.t, ranges, sensor_true)
        return ranges

    def _sense_cloud(self, s: EpisodeState) -> np.ndarray:
        """The 3-D LiDAR's frame (people are cylinders in it) into ``s.cloud``, and the scan the
        mapper takes from it (ground removal, height band, self-filter: jaxwheel.maps.cloud)."""
        scanner, clock, crowd = self.nav.scanner, self.clock, self.crowd
        people = (s.people_xy, crowd.radii) if crowd is not None and len(s.people_xy) else (None, None)
        s.cloud = scanner.cloud(self.setup.scan_key, s.step, s.pose_true, *people, t=s.t)
        clock.stop("scan")
        clock.start()
        ranges = scanner.to_grid.scan(s.cloud.points, scanner.row_bins)
        clock.stop("mapping")
        clock.start()
        return ranges

    def localize(self, s: EpisodeState, ranges: np.ndarray | None) -> None:
        """``sim.localization=lidar``: KISS-ICP registers this period's cloud (the 3-D LiDAR's
        frame, else the planar scan lifted to 3-D) and corrects the estimate (REP-105 map ->
        odom, jaxwheel.sim.localization); rejected frames for too long: a safe stop."""
        loc = self.nav.localizer
        if loc is None or ranges is None:
            return
        self.clock.start()
        cloud = getattr(s, "cloud", None)  # the 3-D LiDAR's frame, if it sensed one
        if cloud is not None and abs(float(cloud.t) - s.t) < 1e-9:
            points, lidar_to_base = cloud.points, cloud.lidar_to_base
        else:
            points, lidar_to_base = self.nav.planar_cloud(ranges)
        s.pose_est, event = loc.correct(s.t, points, lidar_to_base)
        self.clock.stop("localization")
        if event:
            self.log.events.append((s.t, event))
        if loc.lost:
            s.outcome, s.message = OUTCOME_SAFE_STOP, loc.lost

    def map(self, s: EpisodeState, ranges: np.ndarray | None) -> LocalView:
        """Fuse the scan at the estimated pose (the people tracker too); the local SDF."""
        nav, clock = self.nav, self.clock
        if ranges is not None:
            clock.start()
            sensor_est = nav.scanner.sensor_pose(s.pose_est)
            nav.known.update(ranges, sensor_est)
            if self.crowd is not None:
                # The tracker sees what the chair sees: its pose estimate and its own map.
                lidar = self.sim.lidar
                self.crowd.observe(s.t, ranges, nav.scanner.angles, sensor_est, nav.known.grid,
                                   lidar.range_min, lidar.range_max)
            clock.stop("mapping")
        clock.start()
        known = nav.known.grid
        sdf, sdf_values, sdf_window = nav._local_sdf(known, s.pose_est, self.setup.window_cells)
        clock.stop("sdf")
        return LocalView(known, sdf, sdf_values, sdf_window)

    # ------------------------------------------------------------------ replan
    def replan(self, s: EpisodeState, view: LocalView) -> None:
        """A* on the inflated known map when the :class:`ReplanPolicy` says so."""
        from jaxwheel.planning.path import driven_manoeuvre, has_manoeuvre

        self.clock.start()
        p = s.goals.pursuit
        blocked = False
        if p.path_poses is not None and self.policy.on_blocked:
            blocked = self.nav._blocked(p.path_poses, s.pose_est, view.sdf_values, view.sdf_window)
        requested = bool(s.out is not None and s.out.request_replan)
        # The final approach or a narrow-passage manoeuvre being driven (the bridge's rule too).
        driving = driven_manoeuvre(p.path, s.pose_est) if p.path is not None else ""
        if self.policy.reason(s.t, s.last_plan_t, needed=p.need_plan, blocked=blocked,
                              requested=requested, on_manoeuvre=bool(driving)):
            new_path, why = self.nav._plan(view.known, s.pose_est, s.goals.target,
                                           driving == "approach")
            s.last_plan_t = s.t
            s.replans += 1
            p.need_plan = False
            if blocked:
                self.log.events.append((s.t, "replan: path blocked by a new obstacle"))
            # Part-way through a manoeuvre a replan that found none (the map got tighter) keeps
            # the current one rather than fall back to "turn at the goal" or the A* tangents.
            keep = driving if (new_path is not None and driving and not blocked
                               and not has_manoeuvre(new_path, driving)) else ""
            self._take_plan(s, new_path, why, keep)
        self.clock.stop("planning")

    def _take_plan(self, s: EpisodeState, new_path, why, keep: str) -> None:
        """Adopt the new path, keep the current manoeuvre (``keep``: its kind, "approach" or
        "passage"), or clear the path (no plan; ``why`` is the planner's NoPathError or its
        message)."""
        from jaxwheel.planning.passages import PassageTooNarrowError

        p, k, t, events = s.goals.pursuit, s.goals.index, s.t, self.log.events
        if new_path is None:
            p.clear_path(t, str(why))
            if isinstance(why, PassageTooNarrowError) and not p.verdict:
                p.verdict = str(why)
                events.append((t, f"goal {k}: {why}"))
            self.path_changed(s)
            return
        if keep:
            if not p.keeping:
                note = new_path.approach_note if keep == "approach" else new_path.passage_note
                events.append((t, f"goal {k}: keeping the current manoeuvre ({note})"))
            p.keeping = True
            p.no_path_since = None
            return
        p.adopt(new_path)
        self.log.plans.append(PlanSnapshot(t, p.path_poses.copy(), k))
        approach = new_path.approach_start >= 0
        if approach != p.approach_active:
            note = new_path.approach_note
            events.append((t, f"goal {k}: {note}" if approach else
                           f"goal {k}: plain A* path ({note})"))
        p.approach_active = approach
        p.goal = s.goals.target
        if new_path.goal_moved:
            p.goal = np.array([*p.path_poses[-1, :2], p.goal[2]])
            events.append((t, f"goal {k} inside an obstacle: planner moved it "
                              f"to ({p.goal[0]:.2f}, {p.goal[1]:.2f})"))
        self.path_changed(s)

    # ------------------------------------------------------------------ control
    def control(self, s: EpisodeState, view: LocalView) -> tuple[np.ndarray, str | None]:
        """The command, and why the controller gives up (its safe stop after the recoveries)."""
        p = s.goals.pursuit
        if p.path is None:
            # Brake to zero: the chair waits for the map to change or the no-path timeout.
            s.out = ControlOutput(command=np.zeros(2), status="no_path", message=p.no_path_msg)
        else:
            s.out = self._compute(s, view)
        out = s.out
        command = np.asarray(out.command, dtype=float).reshape(2)
        if not np.all(np.isfinite(command)):
            command = np.zeros(2)
        s.status = out.status
        stopped = None
        if s.status == STATUS_STOPPED:
            if p.recoveries < self.sim.recovery_attempts:
                p.recoveries += 1
                self.log.events.append((s.t, f"controller safe stop ({out.message}); goal re-sent"))
                self.nav.controller.reset()
                p.need_plan = True
            else:
                stopped = out.message or "controller stopped and could not recover"
        elif s.status == STATUS_ARRIVED:
            command = np.zeros(2)
        return command, stopped

    def _compute(self, s: EpisodeState, view: LocalView) -> ControlOutput:
        p = s.goals.pursuit
        centres = radii = None
        if self.crowd is not None:
            horizon, model_dt = self.nav.controller_horizon()
            centres, radii = self.crowd.tracked_predictions(s.t, horizon, model_dt)
        inp = ControlInput(
            pose=s.pose_est.copy(),
            velocity=s.vel_meas.copy(),
            goal=np.asarray(p.goal, dtype=float),
            sdf=view.sdf,
            time=s.t,
            obstacle_centres=centres,
            obstacle_radii=radii,
        )
        t0 = time.perf_counter()
        self.clock.start()
        out = self.nav.controller.compute(inp)
        self.clock.stop("controller")
        if not out.solve_ms:
            out.solve_ms = 1e3 * (time.perf_counter() - t0)
        return out

    # ------------------------------------------------------------------ give up
    def _why_give_up(self, s: EpisodeState, stopped: str | None) -> str | None:
        """Why the current goal cannot be reached: the planner's passability verdict (at once), no
        path for ``no_path_timeout_s``, the controller's safe stop, or (no verdict but no motion
        either) no progress for ``stall_timeout_s``. None: carry on."""
        sim, p, t = self.sim, s.goals.pursuit, s.t
        why = stopped
        if p.path is None and p.verdict:
            why = p.verdict  # the passage is too narrow: waiting would not widen it
        elif p.path is None and p.no_path_since is not None and t - p.no_path_since >= sim.no_path_timeout_s:
            why = f"no path to goal {s.goals.index}: {p.no_path_msg}"
        t_ref, p_ref = p.progress_ref
        moved = float(np.hypot(*(s.pose_true[:2] - p_ref[:2]))) + 0.5 * abs(
            float(np.angle(np.exp(1j * (s.pose_true[2] - p_ref[2]))))
        )
        if moved >= sim.stall_distance_m:
            p.progress_ref = (t, s.pose_true.copy())
        elif why is None and t - t_ref >= sim.stall_timeout_s:
            why = f"no progress for {sim.stall_timeout_s:g} s (last status {s.status})"
        return why

    def give_up(self, s: EpisodeState, command: np.ndarray, why: str | None) -> np.ndarray:
        """Skip to the next goal (``sim.skip_unreachable_goals``, as the user sends the next of
        the paper's goals that fell inside walls) or stop safely; the command to send."""
        if why is None:
            return command
        if self.sim.skip_unreachable_goals and s.goals.has_next:
            self.log.events.append((s.t, f"goal {s.goals.index} skipped: {why}"))
            self.next_goal(s, skip=True)
        else:
            s.outcome, s.message = OUTCOME_SAFE_STOP, why
        return np.zeros(2)

    # ------------------------------------------------------------------ physics
    def physics(self, s: EpisodeState, command: np.ndarray) -> None:
        """The chair executes the command for one period; the exact collision test."""
        setup, clock = self.setup, self.clock
        clock.start()
        s.chair, info, collides, clearance = setup.physics(
            setup.params, s.chair, command.astype(np.float32), setup.chair_key, s.step)
        s.collides, s.clearance = bool(collides), float(clearance)
        s.vel_true = np.asarray(info.velocity_true, dtype=float)
        s.vel_meas = np.asarray(info.velocity_measured, dtype=float)
        s.pose_est = np.asarray(info.pose_estimate, dtype=float)
        if self.nav.localizer is not None:  # sim.localization=lidar: map -> odom ∘ wheel odometry
            s.pose_est = self.nav.localizer.predict(np.asarray(s.chair.pose, dtype=float))
        clock.stop("physics")
        if s.step == 0:
            s.first_step_wall_s = time.perf_counter() - setup.wall0
            s.first_step_cpu_s = time.process_time() - setup.cpu0
            clock.counting = True
        s.step += 1
