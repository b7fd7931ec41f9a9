"""A simulated episode on ROS 2 (``sim.ros2.enabled=true``, issue 22): after every control
period the episode's state goes out on the bridge's topics, stamped with simulated time and
paced to real time x ``sim.ros2.rate_factor``, so RViz 2 or Foxglove (``use_sim_time``) show it
live; a goal clicked there (``/goal_pose``) becomes the episode's next goal.

Topics: ``/clock``; ``/tf`` map -> odom (identity: the simulator's estimate is in the map
frame) -> base_link (the pose the controller uses); ``/tf_static`` base_link -> lidar;
``/odom``; ``/scan`` (the LiDAR's planar scan, or the 3-D LiDAR's flattened one); ``/points``
(the 3-D LiDAR's frames, ``sim.lidar.model=helios``); ``/cmd_vel``
(the command sent); ``/plan`` (per new path); ``/local_plan`` (the MPC's prediction);
``/via_points``; ``/map`` (the known map, at most every ``map_period_s`` when it changed);
``/diagnostics`` (sim time, achieved rate factor, goal, controller status).

A received goal is checked like the bridge's (frame ``map`` or ``odom``, finite, a planar unit
quaternion, on the map; one in collision is moved or refused by the planner's
``start_goal_policy``, as the episode's own goals); a bad one is logged once and shown in
``/diagnostics``. It is inserted after the goal being pursued; after the last goal the episode
waits ``wait_for_goal_s`` (wall clock) for one before it ends.
"""

from __future__ import annotations

import math
import time
from collections import deque

import numpy as np

from jaxwheel.bridge.inputs import GoalError, MapBounds, parse_goal
from jaxwheel.bridge.ros2_inputs import Ros2InputError, goal_pose
from jaxwheel.errors import ConfigError, JaxwheelError
from jaxwheel.maps.grid import OccupancyGrid
from jaxwheel.ros2 import convert
from jaxwheel.ros2 import messages as m
from jaxwheel.sim.goals import GoalPursuit
from jaxwheel.sim.record import OUTCOME_REACHED

FRAMES = ("map", "odom", "base_link", "lidar")
OUTPUTS = ("clock", "tf", "tf_static", "odom", "scan", "points", "cmd_vel", "plan",
           "local_plan", "via_points", "map", "diagnostics")
WAIT_POLL_S = 0.05  # while waiting for a goal after the last one
RATE_WINDOW_PERIODS = 50  # /diagnostics' achieved rate_factor: over this many recent periods


class SimRos2Session:
    """One episode's ROS 2 side; :meth:`after_step` after each ``loop.step``, :meth:`close`."""

    def __init__(self, cfg, nav, grid, log) -> None:
        self.cfg = cfg  # SimRos2Config
        self.nav = nav
        self.grid = grid  # the true map (goal bounds, collision moves)
        self.log = log  # the episode's EpisodeLog (events)
        self.wall0 = time.monotonic()  # wall time of sim time 0 (pacing)
        self.recent: deque = deque(maxlen=RATE_WINDOW_PERIODS)  # (wall, sim time) per period
        self.last_map_t = -math.inf
        self.map_sent: np.ndarray | None = None
        self.path_sent = None
        self.goals_received = 0
        self.goals_ignored = 0
        self.last_ignored = ""
        self.node, self.writers, self.goal_reader = self._open()
        self._publish_static()

    def _open(self):
        try:
            from jaxwheel.ros2.node import Ros2Node
            from jaxwheel.ros2.topics import topic_spec
        except ImportError as exc:
            raise JaxwheelError(f"sim.ros2.enabled: needs cyclonedds (pip install cyclonedds): "
                                f"{exc}") from None
        try:
            node = Ros2Node(self.cfg.domain_id, self.cfg.interface or None,
                            tuple(self.cfg.peers))
        except ConfigError:
            raise
        except Exception as exc:  # noqa: BLE001 - DDS errors: one line
            raise JaxwheelError(f"sim.ros2: cannot start DDS on domain {self.cfg.domain_id}: "
                                f"{exc}") from None
        writers = {}
        for key in OUTPUTS:
            spec = topic_spec(key)
            writers[key] = node.publisher(spec.name, spec.type, spec.writer_qos)
        spec = topic_spec("goal_pose")
        return node, writers, node.subscriber(spec.name, spec.type, spec.reader_qos)

    def close(self) -> None:
        self.node.close()

    # ------------------------------------------------------------------ each period
    def after_step(self, s, loop) -> None:
        """Publish this period, take goals, pace to the rate factor; after the last goal, wait
        for one (the episode goes on with it)."""
        self._publish(s, loop)
        self._take_goals(s, loop)
        self._pace(s.t)
        if s.outcome == OUTCOME_REACHED and self.cfg.wait_for_goal_s > 0:
            self._wait_for_goal(s, loop)

    def _pace(self, t: float) -> None:
        """Sleep until real time x rate_factor reaches ``t``. A loop more than a period behind
        (the first period's compilation, a stall) goes on from where it is instead of running
        unpaced until it caught up (a burst RViz would show as a fast-forward)."""
        factor = self.cfg.rate_factor
        if factor > 0:
            now = time.monotonic()
            delay = self.wall0 + t / factor - now
            if delay > 0:
                time.sleep(delay)
            elif -delay > self.nav.sim.dt / factor:
                self.wall0 = now - t / factor
        self.recent.append((time.monotonic(), t))

    def _publish(self, s, loop) -> None:
        w, t = self.writers, s.t
        w["clock"].publish(m.Clock(convert.time_msg(t)))
        map_to_odom, odom_pose = self._frames(s)
        transforms = [convert.transform_stamped("map", "odom", *map_to_odom, t),
                      convert.transform_stamped("odom", "base_link", *odom_pose, t)]
        if self.cfg.truth_frame:  # the simulator's true pose, beside the estimate
            transforms.append(convert.transform_stamped("map", self.cfg.truth_frame,
                                                        *np.asarray(s.pose_true, float), t))
        w["tf"].publish(m.TFMessage(transforms))
        w["odom"].publish(convert.odometry_msg(odom_pose, s.vel_meas, t))
        steps = loop.log.steps
        if steps["command"]:
            w["cmd_vel"].publish(convert.twist_msg(*np.asarray(steps["command"][-1], float)))
        self._publish_scan(t, loop.log)
        self._publish_cloud(t, s.cloud)
        self._publish_control(t, s)
        self._publish_map(t)
        w["diagnostics"].publish(self._diagnostics(s))

    def _frames(self, s) -> tuple[np.ndarray, np.ndarray]:
        """REP-105's map -> odom and odom -> base_link. With sim.localization=lidar the
        localiser's KISS-ICP correction and its drifting wheel odometry (their composition is
        the estimate the controller uses); otherwise the estimate in the map frame (identity)."""
        loc = self.nav.localizer
        if loc is None:
            return np.zeros(3), np.asarray(s.pose_est, float)
        return np.asarray(loc.map_to_odom, float), np.asarray(loc.odometry.pose, float)

    def _publish_scan(self, t: float, log) -> None:
        if not log.scans_t or abs(log.scans_t[-1] - t) > 1e-9:
            return  # no scan this period (or scans not kept)
        lidar = self.nav.sim.lidar
        ranges = np.asarray(log.scans_r[-1], np.float32)
        amin, inc = math.radians(lidar.angle_min_deg), lidar.angle_increment
        self.writers["scan"].publish(convert.laser_scan_msg(
            ranges, amin, inc, lidar.range_min, lidar.range_max, t, "lidar", self.nav.sim.dt))

    def _publish_cloud(self, t: float, cloud) -> None:
        """The 3-D LiDAR's frame of this period (sim.lidar.model=helios), unorganised, in the
        LiDAR's frame (NaN rows: no return)."""
        if cloud is not None and abs(float(cloud.t) - t) < 1e-9:
            self.writers["points"].publish(convert.cloud_msg(cloud.points, t, "lidar"))

    def _publish_control(self, t: float, s) -> None:
        path = s.goals.pursuit.path_poses
        if path is not None and path is not self.path_sent:
            self.path_sent = path
            self.writers["plan"].publish(convert.path_msg(path, t))
        o = s.out
        if o is not None and o.prediction is not None:
            self.writers["local_plan"].publish(convert.path_msg(o.prediction, t))
        if o is not None and o.via_points is not None:
            self.writers["via_points"].publish(convert.pose_array_msg(o.via_points, t))

    def _publish_map(self, t: float) -> None:
        if t - self.last_map_t < self.cfg.map_period_s:
            return
        self.last_map_t = t
        h, w = self.grid.shape  # (the known map is padded to the shape bucket)
        data = np.asarray(self.nav.known.grid.data)[:h, :w]
        if self.map_sent is not None and np.array_equal(data, self.map_sent):
            return
        self.map_sent = data.copy()
        g = self.grid
        self.writers["map"].publish(convert.occupancy_grid_msg(
            OccupancyGrid(self.map_sent, g.resolution, g.origin), t))

    def _publish_static(self) -> None:
        r = self.nav.robot
        self.writers["tf_static"].publish(m.TFMessage([convert.transform_stamped(
            "base_link", "lidar", r.lidar_x, r.lidar_y, r.lidar_yaw, 0.0, r.lidar_z)]))

    def _diagnostics(self, s):
        values = {"sim_time_s": s.t, "rate_factor": self._achieved_rate(),
                  "goal_index": s.goals.index, "goals": len(s.goals.goals),
                  "controller_status": s.status, "outcome": s.outcome or "",
                  "goals_received": self.goals_received, "goals_ignored": self.goals_ignored,
                  "last_ignored": self.last_ignored}
        return m.DiagnosticArray(convert.header(s.t, ""), [convert.diagnostic_status(
            "jaxwheel_sim: episode", 1 if self.last_ignored else 0,
            self.last_ignored or "ok", values)])

    def _achieved_rate(self) -> float:
        """Simulated over wall seconds across the last RATE_WINDOW_PERIODS periods."""
        if len(self.recent) < 2:
            return math.nan
        (w0, t0), (w1, t1) = self.recent[0], self.recent[-1]
        return (t1 - t0) / (w1 - w0) if w1 > w0 else math.nan

    # ------------------------------------------------------------------ goals
    def _take_goals(self, s, loop) -> bool:
        """Each valid /goal_pose goes after the goal being pursued; True if one came."""
        took = False
        for msg in self.goal_reader.take():
            if not hasattr(msg, "header"):
                continue  # an invalid sample (a writer went away)
            self.goals_received += 1
            try:
                goal = self._checked_goal(msg)
            except (Ros2InputError, GoalError, ConfigError) as exc:
                self._ignore(s.t, str(exc))
                continue
            self._insert_goal(s, loop, goal)
            took = True
        return took

    def _checked_goal(self, msg) -> np.ndarray:
        g = self.grid
        q = goal_pose(msg, "map", "odom", (0.0, 0.0, 0.0), self.cfg.goal_max_abs_z_m)
        h, w = g.shape
        pose = parse_goal(q, MapBounds(tuple(float(v) for v in g.origin), w * g.resolution,
                                       h * g.resolution))
        from jaxwheel.sim.endpoints import free_goals

        planner, nav = self.nav.planner_cfg, self.nav
        goals, notes = free_goals(pose[None], nav.collision, g, nav.robot,
                                  planner.start_goal_policy, planner.nearest_free_radius_m,
                                  nav.sim.moved_goal_clearance_m)
        for note in notes:
            self.log.events.append((0.0, f"ROS 2 goal: {note}"))
        return np.asarray(goals[0], float)

    def _ignore(self, t: float, reason: str) -> None:
        self.goals_ignored += 1
        if reason != self.last_ignored:
            print(f"ros2: ignored goal: {reason}", flush=True)
        self.last_ignored = reason
        self.log.events.append((t, f"ROS 2 goal ignored: {reason}"))

    def _insert_goal(self, s, loop, goal: np.ndarray) -> None:
        """The episode's next goal: after the one pursued, or pursued now if all were reached."""
        seq = s.goals
        at = min(seq.index + 1, len(seq.goals))
        seq.goals = np.insert(seq.goals, at, goal, axis=0)
        self.log.events.append((s.t, f"ROS 2 goal {at}: {np.round(goal, 3).tolist()}"))
        if seq.index == at:  # every goal was reached: this one is pursued from now on
            seq.pursuit = GoalPursuit(seq.goals[at], (s.t, np.asarray(s.pose_true).copy()))
            s.outcome, s.message = None, ""
            s.step += 1  # (the arrival's period was logged without physics: time moves on)
            self.nav.controller.reset()
            loop.path_changed(s)

    def _wait_for_goal(self, s, loop) -> None:
        deadline = time.monotonic() + self.cfg.wait_for_goal_s
        print(f"ros2: episode done; waiting {self.cfg.wait_for_goal_s:g} s for a /goal_pose",
              flush=True)
        while s.outcome == OUTCOME_REACHED and time.monotonic() < deadline:
            time.sleep(WAIT_POLL_S)
            self.writers["clock"].publish(m.Clock(convert.time_msg(s.t)))
            self._take_goals(s, loop)
        # (the sim clock stood still meanwhile; pacing resumes from here)
        self.recent.clear()
        self.wall0 = time.monotonic() - (s.t / self.cfg.rate_factor if self.cfg.rate_factor
                                         else 0.0)
