"""The bridge's ROS 2 side (``ros2.enabled=true``, issue 22): one thread, never the control
thread, does all the DDS work (:class:`jaxwheel.ros2.node.Ros2Node`, cyclonedds).

Inputs, taken every ``1 / ros2.poll_rate_hz``:

- ``/scan`` (LaserScan) or ``/points`` (PointCloud2), ``ros2.sensor``: checked and converted
  (:mod:`jaxwheel.bridge.ros2_inputs`) to the scan socket's messages and handed to
  ``Bridge._on_scan``: from there on the same path as the scan socket's (mapping, clouds,
  localisation, the scans watchdog);
- ``/goal_pose`` (PoseStamped): the latest valid goal is taken at most every
  ``ros2.goal_min_interval_s`` and goes through ``Bridge.set_goal`` like a UDP goal;
- ``/odom`` (Odometry) with ``ros2.cmd_vel_out`` (a ROS WHILL driver owns the serial port): the
  bridge's odometry (:class:`Ros2DriveLink`).

Outputs: ``/tf`` (map -> odom -> base_link), ``/odom``, ``/local_plan`` (the MPC's prediction)
and ``/via_points`` at ``ros2.publish_rate_hz``; ``/plan`` per new plan; ``/map`` when it
changed (latched); ``/tf_static`` (base_link -> lidar) once, latched; ``/diagnostics`` at
``ros2.diagnostics_rate_hz``; ``/cmd_vel`` (Twist) with ``cmd_vel_out``, as soon as the control
thread wrote a command.

The control thread only stores snapshots (one attribute store each: :meth:`BridgeRos2.on_command`,
:meth:`on_reply`) and sets an event; a malformed message is logged (once per reason and
second), counted and its reason shown in ``/diagnostics``, and changes nothing.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from jaxwheel.bridge.diagnostics import log
from jaxwheel.bridge.inputs import GoalError, parse_goal
from jaxwheel.bridge.ros2_inputs import (
    Ros2InputError,
    cloud_message,
    goal_pose,
    odometry_pose,
    scan_message,
)
from jaxwheel.errors import JaxwheelError
from jaxwheel.maps.grid import OccupancyGrid
from jaxwheel.ros2 import convert
from jaxwheel.ros2 import messages as m

DIAGNOSTIC_NAME = "jaxwheel_bridge"
RECENT_PERIODS = 200  # control periods the diagnostics' rate and jitter are measured over
LOG_EVERY_S = 1.0  # a repeated bad-input reason is logged at most this often


@dataclass
class InputCounts:
    """What one input topic received (the stats' and diagnostics' figures)."""

    received: int = 0
    ignored: int = 0
    last_ignored: str = ""  # the reason
    logged: tuple[str, float] = ("", -math.inf)

    def as_dict(self) -> dict:
        return {"received": self.received, "ignored": self.ignored,
                "last_ignored": self.last_ignored}


@dataclass
class _Latest:
    """Snapshots from the other threads (each replaced whole)."""

    command: tuple | None = None  # (monotonic, ControlOutput, (v, w)) of the last command sent
    plan: tuple | None = None  # (monotonic, (M, 3) path) of a new plan, until published
    occupancy: np.ndarray | None = None  # the planner's latest grid, until published
    published_map: np.ndarray | None = None
    counts: dict = field(default_factory=dict)


class BridgeRos2:
    """The ROS 2 thread of a :class:`jaxwheel.bridge.node.Bridge`; :meth:`start`, :meth:`stop`."""

    def __init__(self, bridge) -> None:
        self.bridge = bridge
        self.cfg = bridge.cfg.ros2
        self.latest = _Latest()
        self.counts = {k: InputCounts() for k in ("scan", "points", "goal", "odom")}
        self.wake = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._goal_pending = None  # the latest valid goal not taken yet
        self._goal_taken_at = -math.inf
        self._seq = 0
        self.last_ignored = ""  # the reason the latest ignored message was ignored
        self._logged: dict[str, tuple[str, float]] = {}  # the thread's own errors, logged
        self.drive = None  # Ros2DriveLink with cmd_vel_out
        if self.cfg.cmd_vel_out:
            self.drive = bridge.link
            self.drive.ros2 = self
        self.wall_offset = time.time() - time.monotonic()  # ROS stamps are wall-clock time
        self._sent_odometry = self._sent_command = -math.inf  # (their times, published)
        self.node = self._open()

    # ------------------------------------------------------------------ set-up
    def _open(self):
        """The participant, its publishers and subscribers; a clear error at start-up."""
        try:
            from jaxwheel.ros2 import qos
            from jaxwheel.ros2.node import Ros2Node
            from jaxwheel.ros2.topics import topic_spec
        except ImportError as exc:
            raise JaxwheelError(f"ros2.enabled: the ROS 2 transport needs cyclonedds "
                                f"(pip install cyclonedds): {exc}") from None
        cfg = self.cfg
        try:
            node = Ros2Node(cfg.domain_id, cfg.interface or None, tuple(cfg.peers))
        except Exception as exc:  # noqa: BLE001 - DDS errors: one line at start-up
            raise JaxwheelError(f"ros2: cannot start DDS on domain {cfg.domain_id} "
                                f"(interface {cfg.interface!r}): {exc}") from None
        self._writers, self._readers = {}, {}
        outputs = {"tf": "/tf", "tf_static": "/tf_static", "map": cfg.map_topic,
                   "plan": cfg.plan_topic, "local_plan": cfg.local_plan_topic,
                   "via_points": cfg.via_points_topic, "diagnostics": cfg.diagnostics_topic}
        if cfg.cmd_vel_out:
            outputs["cmd_vel"] = cfg.cmd_vel_topic
        elif cfg.odom_topic:
            outputs["odom"] = cfg.odom_topic  # the bridge's own odometry
        for key, name in outputs.items():
            if name:
                spec = topic_spec(key, name)
                self._writers[key] = node.publisher(name, spec.type, spec.writer_qos)
        inputs = {"goal_pose": cfg.goal_topic}
        if cfg.sensor != "none":
            inputs[cfg.sensor] = cfg.scan_topic if cfg.sensor == "scan" else cfg.points_topic
        if cfg.cmd_vel_out:
            inputs["odom"] = cfg.odom_topic
        for key, name in inputs.items():
            if name:
                spec = topic_spec(key, name)
                self._readers[key] = node.subscriber(name, spec.type, spec.reader_qos)
        self._qos = qos
        return node

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="ros2", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self.wake.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        try:
            self.node.close()
        except Exception as exc:  # noqa: BLE001 - shutting down: say so, go on
            log(f"ros2: closing DDS: {exc}")

    # ------------------------------------------------------------------ hooks (other threads)
    def on_command(self, now: float, output, command) -> None:
        """The control thread sent ``command`` (one store; published by the ROS 2 thread)."""
        self.latest.command = (now, output, command)

    def on_reply(self, reply) -> None:
        """The planner feeder's reply: a new path for /plan, the grid for /map."""
        if reply.path is not None:
            self.latest.plan = (time.monotonic(), reply.path)
        if reply.occupancy is not None:
            self.latest.occupancy = reply.occupancy

    # ------------------------------------------------------------------ the thread
    def _run(self) -> None:
        self.bridge.priorities.set_realtime("ros2", 2)
        cfg = self.cfg
        poll, publish = 1.0 / cfg.poll_rate_hz, 1.0 / cfg.publish_rate_hz
        diag = 1.0 / cfg.diagnostics_rate_hz
        self._publish_static()
        next_publish = next_diag = time.monotonic()
        while not self._stop.is_set():
            self.wake.wait(poll)
            self.wake.clear()
            now = time.monotonic()
            try:
                self._cycle(now)
                if now >= next_publish:
                    next_publish = max(next_publish + publish, now)
                    self._publish_state()
                if now >= next_diag:
                    next_diag = max(next_diag + diag, now)
                    self._publish("diagnostics", self.diagnostics(now))
            except Exception as exc:  # noqa: BLE001 - the thread must not die: log, go on
                self._log_once("internal", f"ros2 thread: {type(exc).__name__}: {exc}")

    def _cycle(self, now: float) -> None:
        """Inputs taken, the command, a new plan and map published."""
        self._take_inputs(now)
        if self.drive is not None:
            self.drive.publish_pending(self)
        plan = self.latest.plan
        if plan is not None:
            self.latest.plan = None
            self._publish("plan", convert.path_msg(plan[1], self.stamp(plan[0]),
                                                           self.cfg.map_frame))
        self._publish_map(now)

    def _take_inputs(self, now: float) -> None:
        readers = self._readers
        for key, handle in (("scan", self._on_scan), ("points", self._on_points),
                            ("odom", self._on_odom)):
            if key in readers:
                for msg in readers[key].take():
                    self._checked(key, handle, msg, now)
        if "goal_pose" in readers:
            for msg in readers["goal_pose"].take():
                self._checked("goal", self._on_goal, msg, now)
        self._apply_goal(now)

    def _checked(self, kind: str, handle, msg, now: float) -> None:
        if not hasattr(msg, "header"):
            return  # an invalid sample: a writer went away (no data)
        counts = self.counts[kind]
        counts.received += 1
        try:
            handle(msg, now)
        except (Ros2InputError, GoalError) as exc:
            counts.ignored += 1
            counts.last_ignored = str(exc)
            self.last_ignored = str(exc)  # (each reason names its message type)
            self._log_ignored(kind, counts, str(exc))

    def _log_ignored(self, kind: str, counts: InputCounts, reason: str) -> None:
        text, t = counts.logged
        now = time.monotonic()
        if text == reason and now - t < LOG_EVERY_S:
            return
        counts.logged = (reason, now)
        if kind == "goal":
            text = reason if reason.startswith("goal") else f"goal: {reason}"  # (parse_goal's)
            self.bridge.event("goal_ignored", f"ignored ROS 2 {text}", source="ros2")
        else:
            log(f"ros2: ignored {kind} message: {reason}")

    def _log_once(self, key: str, text: str) -> None:
        """An error of the thread itself: logged at most every LOG_EVERY_S per text."""
        last = self._logged.get(key, ("", -math.inf))
        now = time.monotonic()
        if last[0] != text or now - last[1] >= LOG_EVERY_S:
            self._logged[key] = (text, now)
            log(text)

    # ------------------------------------------------------------------ inputs
    def _on_scan(self, msg, now: float) -> None:
        self._seq += 1
        self.bridge._on_scan(scan_message(msg, self.cfg.lidar_frame, self._seq, now), now)

    def _on_points(self, msg, now: float) -> None:
        r = self.bridge.robot
        frames = {self.cfg.lidar_frame: (r.lidar_x, r.lidar_y, r.lidar_z, r.lidar_yaw),
                  self.cfg.base_frame: (0.0, 0.0, 0.0, 0.0)}
        self._seq += 1
        self.bridge._on_scan(cloud_message(msg, frames, self._seq, now), now)

    def _on_odom(self, msg, now: float) -> None:
        pose, velocity = odometry_pose(msg, self.cfg.odom_frame, self.cfg.base_frame)
        self.drive.driver_odometry(pose, velocity, now)

    def _on_goal(self, msg, now: float) -> None:
        """Checked now (a bad goal is reported even in a flood); taken by :meth:`_apply_goal`."""
        cfg, bridge = self.cfg, self.bridge
        goal = goal_pose(msg, cfg.map_frame, cfg.odom_frame,
                         bridge.inputs.correction.map_to_odom, cfg.goal_max_abs_z_m)
        parse_goal(goal, bridge.cfg.map_bounds)  # GoalError: outside the map, not a unit q
        self._goal_pending = goal

    def _apply_goal(self, now: float) -> None:
        """The latest valid goal, at most every goal_min_interval_s (a flood: latest wins)."""
        if self._goal_pending is None or now - self._goal_taken_at < self.cfg.goal_min_interval_s:
            return
        goal, self._goal_pending = self._goal_pending, None
        self._goal_taken_at = now
        self.bridge.set_goal(goal)

    # ------------------------------------------------------------------ outputs
    def stamp(self, monotonic_s: float) -> float:
        return monotonic_s + self.wall_offset

    def _publish(self, key: str, msg) -> None:
        writer = self._writers.get(key)
        if writer is not None:
            writer.publish(msg)

    def publish_twist(self, v: float, w: float) -> None:
        """/cmd_vel (cmd_vel_out): the ROS 2 thread's, or the caller's at shutdown."""
        self._publish("cmd_vel", convert.twist_msg(v, w))

    def _publish_static(self) -> None:
        cfg, r = self.cfg, self.bridge.robot
        t = self.stamp(time.monotonic())
        self._publish("tf_static", m.TFMessage([convert.transform_stamped(
            cfg.base_frame, cfg.lidar_frame, r.lidar_x, r.lidar_y, r.lidar_yaw, t, r.lidar_z)]))

    def _publish_state(self) -> None:
        """/tf (map -> odom -> base_link), /odom, /local_plan, /via_points."""
        cfg, inputs = self.cfg, self.bridge.inputs
        odometry, correction = inputs.odometry, inputs.correction
        # Each odometry sample and command once: tf2 drops (and warns about) a transform
        # repeated with the same stamp, e.g. while the chair's data sets are frozen.
        if odometry.time > self._sent_odometry:
            self._sent_odometry = odometry.time
            t = self.stamp(odometry.time)
            mo = correction.map_to_odom
            self._publish("tf", m.TFMessage([
                convert.transform_stamped(cfg.map_frame, cfg.odom_frame, *mo, t),
                convert.transform_stamped(cfg.odom_frame, cfg.base_frame, *odometry.pose, t)]))
            self._publish("odom", convert.odometry_msg(odometry.pose, odometry.velocity, t,
                                                       cfg.odom_frame, cfg.base_frame))
        command = self.latest.command
        if command is not None and command[0] > self._sent_command:
            self._sent_command = command[0]
            t, output = self.stamp(command[0]), command[1]
            if output.prediction is not None:
                self._publish("local_plan", convert.path_msg(output.prediction, t,
                                                             cfg.map_frame))
            if output.via_points is not None:
                self._publish("via_points", convert.pose_array_msg(output.via_points, t,
                                                                   cfg.map_frame))

    def _publish_map(self, now: float) -> None:
        grid, latest = self.latest.occupancy, self.latest
        if grid is None or "map" not in self._writers:
            return
        latest.occupancy = None
        if latest.published_map is not None and np.array_equal(grid, latest.published_map):
            return
        latest.published_map = grid
        mc = self.bridge.cfg.map
        self._publish("map", convert.occupancy_grid_msg(
            OccupancyGrid(grid, mc.resolution, tuple(mc.origin)), self.stamp(now),
            self.cfg.map_frame))

    # ------------------------------------------------------------------ diagnostics
    def diagnostics(self, now: float):
        """/diagnostics: the control loop (rate and jitter over the last RECENT_PERIODS ticks,
        deadline misses, watchdog state, last stop reason) and the ROS 2 inputs."""
        b = self.bridge
        fault = b.fault()
        stops = b.watchdog.stops
        loop = {"rate_hz": math.nan, "jitter_p99_ms": math.nan, "deadline_misses": 0}
        timer = b.timer
        if timer is not None:
            periods = np.asarray(timer.periods[-RECENT_PERIODS:], float)
            if len(periods):
                loop["rate_hz"] = len(periods) / float(periods.sum())
                loop["jitter_p99_ms"] = float(np.percentile(
                    1e3 * np.abs(periods - timer.period), 99))
            loop["deadline_misses"] = timer.deadline_misses
        values = {**loop, "ticks": timer.ticks if timer is not None else 0,
                  "watchdog": "stopped" if b.watchdog.faulted else "ok",
                  "fault": fault, "last_stop_reason": stops[-1].reason if stops else "",
                  "stops": len(stops), "goal_seq": b.inputs.goal.seq,
                  "controller_status": b.goals.status, "goals_reached": b.goals.reached,
                  "link": "connected" if b.link.connected else (b.link_error or "down")}
        level = 2 if fault else 0
        inputs = {}
        for kind, c in self.counts.items():
            for k, v in c.as_dict().items():
                inputs[f"{kind}_{k}"] = v
        bad = self.last_ignored
        statuses = [
            convert.diagnostic_status(f"{DIAGNOSTIC_NAME}: control loop", level, fault or "ok",
                                  values, "whill"),
            convert.diagnostic_status(f"{DIAGNOSTIC_NAME}: ros2 inputs", 1 if bad else 0,
                                  bad or "ok", inputs)]
        return m.DiagnosticArray(convert.header(self.stamp(now), ""), statuses)

    def stats(self) -> dict:
        return {kind: c.as_dict() for kind, c in self.counts.items()}
