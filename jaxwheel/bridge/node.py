"""The bridge's threads and its control loop (start-up: :mod:`jaxwheel.bridge.runtime`).

Threads (the control loop never waits on the others; values cross as whole snapshots, see
:mod:`jaxwheel.bridge.inputs`):

- **control** (main thread): a monotonic-clock schedule at ``control_rate_hz``. Each tick asks
  the :class:`~jaxwheel.bridge.watchdog.Watchdog`; on any fault it sends zero velocity at once,
  otherwise it runs the deployed controller on the latest odometry, path and SDF and sends
  SET_VELOCITY. It measures period jitter, controller latency and deadline misses.
- **serial**: polls :class:`~jaxwheel.bridge.whill_link.WhillLink` (odometry from motor angles
  on every data set 1), and reopens the port every ``reconnect_interval_s`` after an error.
- **planner**: at ``plan_rate_hz`` sends the new scans, the pose and the goal to the planner
  process (:mod:`jaxwheel.bridge.planner_worker`: mapping, inflation, A*, SDF) and publishes its
  path and SDF for the controller.
- **scans**: a :class:`~jaxwheel.bridge.scan_link.ScanSubscriber`; **goals**: a UDP socket on
  loopback taking ``{"goal": [x, y, theta]}``; **bag**: :mod:`jaxwheel.bridge.bag`.

Timing: tick ``k`` is scheduled at ``s_0 + k / control_rate_hz`` on the monotonic clock; a
deadline miss is a tick whose command is not written within its period (see
:mod:`jaxwheel.bridge.timing`). After start-up the garbage collector's heap is frozen
(``gc_freeze``) so that collections only scan the few objects made per cycle; cycles slower than
``slow_cycle_fraction`` periods are recorded with their phase timings
(:class:`~jaxwheel.bridge.diagnostics.CycleDiagnostics`) in the stats.

Every way out goes through :meth:`Bridge.request_stop` (the loop ends at its next tick) and then
:meth:`Bridge.shutdown`: zero velocity, release host control (SET_JOYSTICK with the user-control
flag), stop the data stream, join the threads, close the planner, the link and the bag.
"""

from __future__ import annotations

import gc
import json
import math
import socket
import sys
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from jaxwheel.bridge.bag import BagLogger, fresh_path, write_json_atomic
from jaxwheel.bridge.config import BridgeConfig
from jaxwheel.bridge.diagnostics import CycleDiagnostics, RunRecord, log, process_start
from jaxwheel.bridge.inputs import Goal, GoalError, Odometry, Plan, SharedInputs, parse_goal
from jaxwheel.bridge.manifest import ChairGeometry
from jaxwheel.bridge.odometry import (
    WheelOdometry,
    outage_travel_bound,
    unambiguous_travel,
    wheel_speeds,
)
from jaxwheel.bridge.planner_worker import LocalizeFrame, PlannerProcess, PlanReply, PlanRequest
from jaxwheel.bridge.priorities import StartupPriority, ThreadPriorities
from jaxwheel.bridge.scan_link import CloudMessage, ScanMessage, ScanSubscriber
from jaxwheel.bridge.timing import (
    GcMonitor,
    LoopTimer,
    StealClock,
    ThreadSchedStat,
    percentiles,
    thread_cpu_and_switches,
)
from jaxwheel.bridge.watchdog import Watchdog
from jaxwheel.bridge.whill_link import LinkError, WhillLink
from jaxwheel.errors import JaxwheelError


class StopNow(Exception):
    """Raised by a stop signal's handler into the control loop's wait for its next tick."""


@dataclass
class _Io:
    """The input threads and their endpoints (closed by :meth:`Bridge.shutdown`)."""

    threads: list[threading.Thread] = field(default_factory=list)
    scans: ScanSubscriber | None = None
    goal_socket: socket.socket | None = None


# Goal, controller and odometry events kept for the stats (all of them go to stdout and the log).
MAX_EVENTS = 200
BAG_NODE = "jaxwheel_bridge"  # the name on the bag's /rosout lines
# Events logged at WARN level in the bag's /rosout (the others at INFO; watchdog stops: WARN).
WARNING_EVENTS = ("goal_ignored", "goal_refused", "pose_uncertain", "pose_ignored",
                  "localization_fallback", "localization_lost", "localization_stop")


@dataclass
class _GoalTracking:
    """The control thread's view of the goal it drives to (only that thread writes these, except
    ``notes``, the planner feeder's)."""

    driven_seq: int = -1  # the goal the controller was last reset for (-1: none yet)
    status: str = ""  # the controller's last status for that goal ("": no output yet)
    fault: str = ""  # a controller safe stop's reason: the bridge is faulted until a new goal
    arrived_seq: int = -1  # the goal whose arrival was reported
    reached: int = 0  # goals reached in this run
    notes: dict[int, str] = field(default_factory=dict)  # goal seq -> the planner's last note


@dataclass
class _LocalizationLog:
    """The planner feeder's record of the localiser's reports (the stats' ``localization``)."""

    frames: int = 0  # registered or rejected
    rejected: int = 0
    ms: list[float] = field(default_factory=list)  # planner-process CPU-side time per frame
    lost: str = ""  # the latest report's
    losses: int = 0  # times localisation was lost

    def as_dict(self, mode: str, correction) -> dict:
        return {"mode": mode, "frames": self.frames, "frames_rejected": self.rejected,
                "register_ms": percentiles(self.ms), "losses": self.losses,
                "map_to_odom": [round(float(v), 4) for v in correction.map_to_odom]}


def sensor_pose(pose: np.ndarray, mount: tuple[float, float, float]) -> np.ndarray:
    """The LiDAR's pose: the odometry ``pose`` composed with its (x, y, yaw) ``mount``."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.array([pose[0] + c * mount[0] - s * mount[1],
                     pose[1] + s * mount[0] + c * mount[1], pose[2] + mount[2]])


class Bridge:
    """The bridge's threads and state. Start-up: ``Bridge(cfg, chair, planner)``,
    :meth:`start_io` (serial, scans, goals, planner feeder), :meth:`attach` the loaded
    artifact, then :meth:`run` (the control loop; returns the stats). ``startup``: the
    start-up priority to restore when the loop starts (None: none was raised)."""

    def __init__(self, cfg: BridgeConfig, chair: ChairGeometry, planner: PlannerProcess,
                 out=sys.stdout, startup: StartupPriority | None = None) -> None:
        self.cfg = cfg
        self.robot = chair
        self.planner = planner
        self.out = out
        self.startup = startup
        self.t0 = time.monotonic()
        self.period = cfg.period_s
        self.running = True
        self.planner_problem = ""
        self.record = RunRecord()
        self.record.mark("bridge_created")
        self.artifact = None
        self.controller = None
        self.inputs = SharedInputs(cfg.initial_pose, cfg.goal)
        self._clouds = None  # point-cloud frames -> scans (jaxwheel.bridge.cloud_scans), lazily
        # A planar scan's LiDAR in base_link (the robot's mount), to localise on its beams.
        self._lidar_mount = CloudMessage(0, 0.0, 0, (chair.lidar_x, chair.lidar_y, chair.lidar_z,
                                                     chair.lidar_yaw), None).lidar_to_base()
        self.localization = _LocalizationLog()
        self.odo = WheelOdometry(chair.wheel_radius, chair.tread, cfg.initial_pose,
                                 max_wheel_speed=cfg.odometry_max_wheel_speed_mps,
                                 min_interval=1e-3 * cfg.stream_interval_ms)  # serial thread's
        self.link_error = "not connected yet"
        self.link = WhillLink(cfg.port, chair.tread, cfg.stream_interval_ms,
                              cfg.serial_timeout_s, cfg.frame_stale_s, self._on_data_set_1)
        if cfg.ros2.enabled and cfg.ros2.cmd_vel_out:  # a ROS WHILL driver owns the port
            from jaxwheel.bridge.ros2_drive import Ros2DriveLink

            self.link = Ros2DriveLink(cfg.initial_pose, self._on_odometry)
        # every sensor link is watched: a scan link always has a staleness bound (BridgeConfig)
        self.watchdog = Watchdog(cfg.watchdog, self.period, cfg.scans_watched, self.t0)
        self.priorities = ThreadPriorities(cfg.realtime_priority, cfg.loop_nice, log)
        # (nothing is written before open_logs, after the start-up checks)
        self.bag = BagLogger(cfg.bag_path, lambda: self.priorities.set_realtime("bag", 2),
                             cfg.bag_split_s, cfg.bag_flush_s) if cfg.bag_path else None
        self.stats_path = ""  # chosen by open_logs
        self.guardian = None  # jaxwheel.bridge.guardian.Guardian, set by the start-up
        self.stop_reason = ""
        self._sleeping = False  # the control loop waits for its next tick (StopNow may interrupt)
        self._stats_thread: threading.Thread | None = None
        self._stats_wake = threading.Event()
        self.io = _Io()
        self.timer: LoopTimer | None = None
        self.gc_monitor = GcMonitor()
        self.cycle = CycleDiagnostics()  # the tick in progress
        self._control_input = None  # ControlInput, from attach (imports JAX)
        self._last_sdf = None  # the SDF the controller packed last
        self._plan_path = None  # the path the controller was last given (set_plan)
        self._stops_emitted = 0
        self._planner_error: tuple[int, str] | None = None  # the last one logged
        self.goals = _GoalTracking()  # the control thread's view of goals and controller status
        self.pose_uncertain = ""  # why odometry lost track (an outage too long to bridge)
        self.events: list[dict] = []  # goal / controller / odometry events, for the stats
        self.ros2 = None  # jaxwheel.bridge.ros2_bridge.BridgeRos2 with ros2.enabled (start_io)

    def mark(self, event: str) -> None:
        self.record.mark(event)

    def request_stop(self) -> None:
        """The one stop request (signals, start-up failure, arrival, planner failure,
        ``max_run_s``): the loop ends at its next tick and :meth:`run` calls :meth:`shutdown`."""
        self.running = False

    def stop_from_signal(self, name: str) -> None:
        """A stop signal's handler (main thread): :meth:`request_stop`, and if the control loop
        is waiting for its next tick, end the wait now (the zero goes out at once, not up to a
        period later). Raising only inside that wait leaves every other code path alone."""
        self.stop_reason = self.stop_reason or f"signal {name}"
        self.request_stop()
        if self._sleeping:
            raise StopNow

    # ------------------------------------------------------------------ inputs
    def _on_data_set_1(self, ds, now: float) -> None:
        pose = self.odo.update(ds.right_angle, ds.left_angle, ds.right_speed_kmh, ds.left_speed_kmh,
                               now)
        velocity = self.odo.velocity.copy()
        if self.inputs.publish_odometry(pose, velocity, now):
            self.mark("first_odometry")
            self.inputs.wake_planner.set()
        if self.bag is not None:
            self.bag.put("write_odom", now, pose, velocity)

    def _on_odometry(self, pose: np.ndarray, velocity: np.ndarray, now: float) -> None:
        """A ROS WHILL driver's odometry (ros2.cmd_vel_out), in the bridge's odom frame."""
        if self.inputs.publish_odometry(pose, velocity, now):
            self.mark("first_odometry")
            self.inputs.wake_planner.set()
        if self.bag is not None:
            self.bag.put("write_odom", now, pose, velocity)

    def _on_scan(self, msg: ScanMessage | CloudMessage, now: float) -> None:
        cloud = isinstance(msg, CloudMessage)
        localize = None  # (cloud points or None: the scan's beams, LiDAR in base_link)
        if self.cfg.localization.localizes(cloud):  # KISS-ICP in the planner process
            localize = (msg.points, msg.lidar_to_base()) if cloud else (None, self._lidar_mount)
        if cloud:  # a 3-D LiDAR: its cloud flattened for the mapper
            if self._clouds is None:
                from jaxwheel.bridge.cloud_scans import CloudScans

                self._clouds = CloudScans(self.cfg.cloud, self.robot)
            msg = self._clouds.scan(msg)
            if msg is None:  # nothing usable: as no frame (the scan watchdog's staleness)
                return
        if self.inputs.add_scan(msg, now, localize):
            self.mark("first_scan")
        if localize is not None:
            self.inputs.wake_planner.set()  # mapping + localisation at the sensor rate
        if self.bag is not None:
            self.bag.put("write_scan", now, msg.angle_min, msg.angle_increment, msg.ranges,
                         msg.range_min, msg.range_max)

    def set_goal(self, goal) -> bool:
        """A new goal, ``[x, y, yaw]`` or ``[x, y, qx, qy, qz, qw]`` as decoded from JSON (the
        goal socket's): the planner plans for it and the control loop resets the controller
        (safe-stop latch, stuck detector, warm start, recovery) before it drives to it. Anything
        but finite numbers inside the map is ignored with one line saying why. True: accepted."""
        try:
            pose = parse_goal(goal, self.cfg.map_bounds)
        except GoalError as exc:
            self.event("goal_ignored", f"ignored goal: {exc}")
            return False
        seq = self.inputs.set_goal(pose).seq
        self.event("goal", f"new goal {seq}: {pose.round(3).tolist()}", seq=seq,
                   goal=pose.tolist())
        return True

    def event(self, kind: str, message: str, **fields) -> None:
        """One event: a log line, a JSON line on stdout and (the first MAX_EVENTS) the stats."""
        log(message)
        obj = {"event": kind, "t": round(time.monotonic() - self.t0, 4), "message": message,
               **fields}
        if len(self.events) < MAX_EVENTS:
            self.events.append(obj)
        self.emit(obj)
        if self.bag is not None:  # /rosout
            warning = kind in WARNING_EVENTS or fields.get("status") in ("safe_stop", "nan")
            self.bag.put("write_log", time.monotonic(), f"{kind}: {message}", BAG_NODE, warning)

    # ------------------------------------------------------------------ threads
    def serial_thread(self) -> None:
        self.priorities.serial_tid = threading.get_native_id()
        self.priorities.set_realtime("serial", 0)
        while self.running:
            if not self.link.connected and not self._open_link():
                time.sleep(self.cfg.watchdog.reconnect_interval_s)
                continue
            try:
                self.link.poll()
            except LinkError as exc:
                self.link_error = str(exc)
                log(f"serial error: {exc}")

    def _open_link(self) -> bool:
        try:
            self.link.open()
        except LinkError as exc:
            self.link_error = str(exc)
            return False
        self._bridge_outage()
        self.record.reconnects += 1
        self.link_error = ""
        self.mark("serial_open")
        log(f"serial link open on {self.cfg.port}")
        return True

    def _bridge_outage(self) -> None:
        """The link is back: keep the reference motor angles if the chair cannot have turned a
        wheel half a revolution meanwhile (the next data set 1 then integrates the travel during
        the outage), else drop them and flag the pose uncertain (a ``pose`` stop until
        re-localised with a ``{"pose": [x, y, yaw]}`` datagram)."""
        if self.link.opens <= 1:
            return  # the first open: nothing was missed
        tread = self.robot.tread
        speeds = (*wheel_speeds(*self.odo.velocity, tread),
                  *wheel_speeds(*self.link.last_command, tread))
        bound = outage_travel_bound(speeds, self.cfg.chair_command_timeout_s,
                                    self.cfg.chair_decel_mps2)
        limit = unambiguous_travel(self.robot.wheel_radius)
        if bound < limit:
            self.event("odometry_bridged", f"serial link back: odometry integrates the travel "
                       f"during the outage (at most {bound:.2f} m per wheel < {limit:.2f} m)",
                       bound_m=round(bound, 3))
            return
        self.odo.reset_reference()
        self.pose_uncertain = (f"a wheel may have turned {bound:.2f} m (>= {limit:.2f} m, half a "
                               "revolution) during the serial outage: travel unknown")
        self.event("pose_uncertain", f"pose uncertain: {self.pose_uncertain}; holding still "
                   'until re-localised ({"pose": [x, y, yaw]} to goal_port)')

    def relocalise(self, pose) -> bool:
        """An external pose fix (``{"pose": [x, y, yaw]}``): odometry continues from it."""
        try:
            fixed = parse_goal(pose, self.cfg.map_bounds)
        except GoalError as exc:
            self.event("pose_ignored", f"ignored pose fix: {exc}")
            return False
        self.odo.set_pose(fixed)
        self.pose_uncertain = ""
        self.event("relocalised", f"re-localised at {fixed.round(3).tolist()}",
                   pose=fixed.tolist())
        return True

    def goal_thread(self, sock: socket.socket) -> None:
        self.priorities.set_realtime("goals", 1)
        sock.settimeout(0.2)
        while self.running:
            try:
                data, _ = sock.recvfrom(4096)
            except TimeoutError:
                continue
            except OSError:
                return
            try:
                message = json.loads(data)
                if isinstance(message, dict) and "pose" in message:
                    self.relocalise(message["pose"])
                else:
                    self.set_goal(message["goal"])
            except (ValueError, KeyError, TypeError) as exc:
                log(f"ignored malformed goal message {data[:80]!r}: {exc!r:.80}")

    def planner_thread(self) -> None:
        """Feeds the planner process (scans, pose, goal) and publishes its paths and SDFs."""
        self.priorities.set_realtime("planner", 1)
        problem = self.planner.wait_ready(self.cfg.startup_timeout_s)
        if problem:
            self.planner_problem = problem
            log(f"planner process: {problem}; exiting")
            self.request_stop()
            return
        self.mark("planner_ready")
        from jaxwheel.maps.sdf import SignedDistanceField  # (imports JAX: after the main thread)

        origin = np.asarray(self.cfg.map.origin, np.float32)
        resolution = np.float32(self.cfg.map.resolution)
        wake, inputs = self.inputs.wake_planner, self.inputs
        next_t, again = time.monotonic(), False
        while self.running:
            if not again:
                wake.wait(max(0.0, next_t - time.monotonic()))
            wake.clear()
            if not self.running:
                return
            if inputs.odometry.time == -math.inf:
                continue
            if not (again or self._new_goal() or time.monotonic() >= next_t):
                # a localised scan woke the feeder: map + localise it now, plan on the clock
                if inputs.scans:
                    reply = self._ask_planner(plan=False)[0]
                    if reply is None:
                        return
                    if reply.error:  # (a crashed localiser or mapper: the log says so once)
                        self._log_planner_error(reply)
                continue
            next_t = time.monotonic() + 1.0 / self.cfg.plan_rate_hz
            reply, fresh = self._ask_planner()
            if reply is None:
                return
            sdf = SignedDistanceField(values=reply.sdf_values, origin=origin, resolution=resolution)
            self._publish_reply(reply, sdf)
            again = fresh and reply.path is not None  # the queued scans went in after planning
            # (after a failed plan the next try waits for the plan clock: asking again at once
            # would plan back to back for as long as no path exists, on the chair PC's CPUs)

    def _new_goal(self) -> bool:
        """A goal with no plan made for it yet (plan at once, not on the clock)."""
        plan, goal = self.inputs.plan, self.inputs.goal
        return goal.pose is not None and (plan is None or plan.seq != goal.seq)

    def _ask_planner(self, plan: bool = True) -> tuple[PlanReply | None, bool]:
        """One request with the queued scans, the pose and the goal (``plan`` False: map and
        localise the scans only); (its reply, whether it planned afresh). (None, _): stop
        feeding (the bridge stops, or the planner died)."""
        r, inputs = self.robot, self.inputs
        mount = (r.lidar_x, r.lidar_y, r.lidar_yaw)
        scans = [(msg.ranges, msg.angles, msg.range_min, msg.range_max, sensor_pose(pose, mount),
                  None if frame is None else LocalizeFrame(frame[0], frame[1], t, pose))
                 for msg, pose, frame, t in inputs.take_scans()]
        current, goal = inputs.plan, inputs.goal
        fresh = plan and goal.pose is not None and (current is None or current.seq != goal.seq
                                                     or current.path is None)
        try:
            self.planner.send(PlanRequest(goal.seq, goal.pose if plan else None,
                                          inputs.odometry.pose.copy(), scans, fresh, plan,
                                          self.ros2 is not None))
            reply = None
            while reply is None and self.running:
                reply = self.planner.poll_reply(0.2)
        except (EOFError, OSError, BrokenPipeError):
            log("planner process died: holding still")
            inputs.publish_plan(Plan(goal.seq, None, None))
            return None, fresh
        if reply is not None and reply.localization is not None:
            self._publish_localization(reply.localization)
        return reply, fresh

    def _publish_localization(self, report) -> None:
        """The new ``map -> odom`` for the control loop; the localiser's events; a loss (the
        control thread faults on it, :meth:`_check_localization`)."""
        rec = self.localization
        for text in report.events:
            kind = ("localization_lost" if text.startswith("localization lost") else
                    "localization_fallback" if "rejected" in text else "localization_recovered")
            self.event(kind, text)
        rec.frames, rec.rejected = report.frames, report.rejected
        rec.ms.extend(report.ms)
        if report.lost and not rec.lost:
            rec.losses += 1
        rec.lost = report.lost
        self.inputs.publish_correction(report.map_to_odom, report.lost, time.monotonic())

    def _publish_reply(self, reply: PlanReply, sdf) -> None:
        rec = self.record
        self._goal_note(reply)
        if reply.error:
            rec.plan_failures += 1
            self._log_planner_error(reply)
        elif reply.path is not None:
            rec.plans += 1
            self.mark("first_plan")
            if self.bag is not None:
                self.bag.put("write_path", "/plan", time.monotonic(), reply.path, self._frame())
        self.inputs.publish_plan(Plan(reply.seq, reply.path, sdf, reply.goal))
        rec.plan_ms.append(reply.plan_ms)
        if self.ros2 is not None:
            self.ros2.on_reply(reply)  # /plan, /map (on the ROS 2 thread)

    def _log_planner_error(self, reply: PlanReply) -> None:
        if self._planner_error != (reply.seq, reply.error):  # once, not at every replan
            self._planner_error = (reply.seq, reply.error)
            log(f"planner: {reply.error}")

    def _goal_note(self, reply: PlanReply) -> None:
        """A goal the planner moved (nearest_free) or refused as in collision: one event per
        goal and reason."""
        notes = self.goals.notes
        if not reply.goal_note or notes.get(reply.seq) == reply.goal_note:
            return
        notes[reply.seq] = reply.goal_note
        if reply.goal_refused:
            self.event("goal_refused", f"goal {reply.seq} refused: {reply.goal_note}; holding "
                       "still (send another goal)", seq=reply.seq)
        else:
            self.event("goal_moved", f"goal {reply.seq}: {reply.goal_note}", seq=reply.seq,
                       goal=reply.goal.tolist() if reply.goal is not None else None)

    # ------------------------------------------------------------------ control
    def emit(self, obj: dict) -> None:
        try:
            self.out.write(json.dumps(obj) + "\n")
            self.out.flush()
        except (OSError, ValueError):  # a closed pipe, a hung-up terminal (SIGHUP)
            pass

    def send_zero(self) -> None:
        if self.link.connected:
            try:
                self.link.send_stop()
                self.cycle.sent = time.monotonic()
            except LinkError as exc:
                self.link_error = str(exc)

    def control_tick(self, now: float, lateness: float = 0.0) -> None:
        """One tick: a zero (starting, fault, no plan) or the controller's command, written at
        once; the write time is left in ``self.cycle.sent`` (None: nothing could be written)."""
        odometry = self.inputs.odometry
        if self._holding_for_startup(now, odometry):
            return
        if self.pose_uncertain:
            self.watchdog.report("pose", f"pose uncertain: {self.pose_uncertain}")
        if not self._watchdog_allows(now, odometry, lateness):
            return
        goal = self.inputs.goal
        if goal.seq != self.goals.driven_seq:
            self._start_goal(goal)
        self._check_localization(goal)
        plan = self.inputs.path_for(goal)
        if plan is None or self.goals.fault:
            self.send_zero()  # no goal, no path for it yet, or a safe stop: hold still
            return
        odometry = self._in_map(odometry)
        out = self._run_controller(now, odometry, goal, plan)
        self._track_status(out, goal)
        command = self._checked_command(out)
        if command is None or not self._send_velocity(command):
            return
        self._command_sent(now, odometry, out, command, goal)

    def _in_map(self, odometry: Odometry) -> Odometry:
        """Odometry at the estimated pose: the latest ``map -> odom`` correction (the planner
        process's localiser; zero without one) composed with the latest odometry pose."""
        correction = self.inputs.correction
        if correction.time == -math.inf:
            return odometry
        return odometry._replace(pose=correction.map_pose(odometry.pose))

    def _check_localization(self, goal: Goal) -> None:
        """Localisation lost (KISS-ICP rejected every frame for ``max_fallback_s``): a fault,
        the chair held still until a new goal after it registers again (as a safe stop)."""
        lost = self.inputs.correction.lost
        if lost and not self.goals.fault:
            self.goals.fault = lost
            self.event("localization_stop", f"goal {goal.seq}: holding still: {lost} (until "
                       "a new goal once KISS-ICP registers again)", seq=goal.seq)

    def _start_goal(self, goal: Goal) -> None:
        """A new goal reaches the control thread: a fresh controller (safe-stop latch, stuck
        detector, warm start, recovery state) and a cleared controller fault."""
        tracking = self.goals
        if self.controller is not None:
            self.controller.reset()
        tracking.driven_seq = goal.seq
        tracking.status = ""
        self.record.arrived = False
        if tracking.fault:
            self.event("fault_cleared", f"new goal {goal.seq}: controller fault cleared "
                       f"({tracking.fault})", seq=goal.seq)
            tracking.fault = ""

    def _track_status(self, out, goal: Goal) -> None:
        """Each change of the controller's status is an event; a safe stop faults the bridge
        until a new goal."""
        tracking = self.goals
        if out.status == tracking.status:
            return
        tracking.status = out.status
        detail = f": {out.message}" if out.message else ""
        self.event("controller_status", f"controller, goal {goal.seq}: {out.status}{detail}",
                   status=out.status, seq=goal.seq)
        if out.status == "safe_stop":
            tracking.fault = out.message or "controller safe stop"

    def _holding_for_startup(self, now: float, odometry: Odometry) -> bool:
        """Starting (no odometry, or no scans when required, yet): zero velocity, and give up
        after ``startup_timeout_s``. True if this tick is such a hold."""
        wd = self.watchdog
        if wd.stops:
            return False
        scan_time = self.inputs.scan_time
        starting = odometry.time == -math.inf or (wd.scans_required and scan_time == -math.inf)
        if not starting and self.record.commands_sent == 0:
            # Nothing has moved yet: inputs that went stale while the bridge was starting (the
            # artifact loading) mean "wait for fresh ones", not a stop.
            starting = now - odometry.time > wd.odom_limit_s or (
                wd.scans_required and now - scan_time > self.cfg.watchdog.scan_stale_s)
        if not starting:
            return False
        self.send_zero()  # starting: hold still until odometry (and scans) first arrive
        if now - self.t0 > self.cfg.startup_timeout_s:
            log(f"no odometry{' or scans' if wd.scans_required else ''} within "
                f"startup_timeout_s={self.cfg.startup_timeout_s:g} s ({self.link_error}); "
                "exiting")
            self.record.startup_failed = True
            self.request_stop()
        return True

    def _watchdog_allows(self, now: float, odometry: Odometry, lateness: float) -> bool:
        """The watchdog's verdict; a stop sends zero at once and is reported once."""
        ok, kind, _ = self.watchdog.check(now, self.link.connected, self.link_error,
                                          odometry.time, self.inputs.scan_time, lateness)
        if not ok:
            self.send_zero()
            if len(self.watchdog.stops) > self._stops_emitted:  # a new stop: log it once
                self._stops_emitted = len(self.watchdog.stops)
                stop = self.watchdog.stops[-1]
                log(f"STOP ({stop.kind}): {stop.reason}")
                self.emit({"event": "stop", **stop.as_dict()})
                if self.bag is not None:
                    self.bag.put("write_log", now, f"stop ({stop.kind}): {stop.reason}",
                                 BAG_NODE, True)
            return False
        if kind == "resumed":
            log("inputs fresh again: resuming")
            self.emit({"event": "resumed", "t": now - self.t0})
            self.controller.reset()
        return True

    def _run_controller(self, now: float, odometry: Odometry, goal: Goal, plan: Plan):
        """The controller's output for this tick; its time goes to the cycle and the record."""
        cycle = self.cycle
        cycle.new_sdf = plan.sdf is not self._last_sdf  # the controller packs a new map
        self._last_sdf = plan.sdf
        if plan.path is not self._plan_path:  # a new plan (each planner reply is a new array)
            self.controller.set_plan(plan.path)
            self._plan_path = plan.path
        start = time.monotonic()
        out = self.controller.compute(self._control_input(
            pose=odometry.pose, velocity=odometry.velocity,
            goal=goal.pose if plan.goal is None else plan.goal,  # (where the planner moved it)
            sdf=plan.sdf, time=now - self.t0))
        if self.cfg.debug_controller_delay_s > 0:
            time.sleep(self.cfg.debug_controller_delay_s)
        end = time.monotonic()
        cycle.controller_start, cycle.controller_end = start, end
        self.record.latencies.append(end - start)
        statuses = self.record.statuses
        statuses[out.status] = statuses.get(out.status, 0) + 1
        return out

    def _checked_command(self, out) -> np.ndarray | None:
        """The command to send, or None after an overrun or a non-finite output (a watchdog
        fault: zero sent)."""
        latency = self.record.latencies[-1]
        command = np.asarray(out.command, dtype=float)
        wd = self.cfg.watchdog
        if latency > wd.overrun_periods * self.period:
            self.watchdog.report("overrun", f"controller overrun: step took {1e3 * latency:.1f} ms "
                                            f"(> {wd.overrun_periods:g} periods)")
            self.send_zero()
            return None
        if out.status == "nan" or not np.all(np.isfinite(command)):
            self.watchdog.report("nan", f"non-finite controller output ({out.message})")
            self.send_zero()
            return None
        return command

    def _send_velocity(self, command: np.ndarray) -> bool:
        try:
            self.link.send_velocity(float(command[0]), float(command[1]))
            self.cycle.sent = time.monotonic()
        except LinkError as exc:
            self.link_error = str(exc)
            self.watchdog.report("serial", f"write failed: {exc}")
            return False
        return True

    def _command_sent(self, now: float, odometry: Odometry, out, command: np.ndarray,
                      goal: Goal) -> None:
        """Counting, the first-command event, the bag, arrival."""
        rec = self.record
        rec.commands_sent += 1
        if rec.first_command_s is None:
            rec.first_command_s = self.cycle.sent - process_start()
            self.mark("first_command")
            self.emit({"event": "first_command", "startup_s": rec.first_command_s})
        if self.ros2 is not None:
            self.ros2.on_command(now, out, command)  # one store: /local_plan, /via_points
        if self.bag is not None:
            self.bag.put("write_cmd_vel", now, float(command[0]), float(command[1]))
            if out.prediction is not None:
                self.bag.put("write_path", "/local_plan", now, np.asarray(out.prediction),
                             self._frame())
        tracking = self.goals
        if out.status == "arrived" and tracking.arrived_seq != goal.seq:
            rec.arrived = True
            tracking.arrived_seq = goal.seq
            tracking.reached += 1
            log(f"arrived at goal {goal.seq}: {out.message}")
            self.emit({"event": "arrived", "t": now - self.t0, "seq": goal.seq,
                       "pose": odometry.pose.tolist()})
            if self.cfg.exit_on_arrival:
                self.request_stop()

    # ------------------------------------------------------------------ start-up
    def start_io(self) -> None:
        """Serial link, scan subscriber, goal socket and planner feeder: these run while the
        artifact loads (nothing is commanded before the control loop starts)."""
        cfg, io = self.cfg, self.io
        threads = [threading.Thread(target=self.serial_thread, name="serial", daemon=True),
                   threading.Thread(target=self.planner_thread, name="planner", daemon=True)]
        if cfg.goal_port:  # first: a port in use fails the start-up before anything runs
            io.goal_socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            try:
                io.goal_socket.bind(("127.0.0.1" if cfg.goal_host == "localhost"
                                     else cfg.goal_host, cfg.goal_port))
            except OSError as exc:
                raise JaxwheelError(f"goal_port {cfg.goal_port}: cannot listen on "
                                    f"{cfg.goal_host} ({exc.strerror or exc})") from None
            threads.append(threading.Thread(target=self.goal_thread, args=(io.goal_socket,),
                                            name="goals", daemon=True))
        if cfg.scan_port:
            io.scans = ScanSubscriber(cfg.scan_host, cfg.scan_port, self._on_scan,
                                      cfg.watchdog.reconnect_interval_s,
                                      thread_init=lambda: self.priorities.set_realtime("scans", 1))
        if cfg.ros2.enabled:  # (DDS errors: one line at start-up, before anything runs)
            from jaxwheel.bridge.ros2_bridge import BridgeRos2

            self.ros2 = BridgeRos2(self)
        io.threads = threads
        for t in io.threads:
            t.start()
        if io.scans is not None:
            io.scans.start()
        if self.ros2 is not None:
            self.ros2.start()
        if self.inputs.goal.pose is not None:
            self.inputs.wake_planner.set()
        self.mark("io_started")

    def open_logs(self) -> None:
        """After the start-up checks (ports, artifact) passed: the bag and the stats file get
        their names (never an existing path: :func:`jaxwheel.bridge.bag.fresh_path`) and are
        created; announced as the ``logs`` event. Before this nothing is written."""
        if self.bag is not None:
            self.bag.open()
            if self.bag.path != self.cfg.bag_path:
                log(f"bag_path {self.cfg.bag_path} exists (kept): this run's bag is {self.bag.path}")
        if self.cfg.stats_path:
            self.stats_path = fresh_path(self.cfg.stats_path)
            if self.stats_path != self.cfg.stats_path:
                log(f"stats_path {self.cfg.stats_path} exists (kept): this run's stats go to "
                    f"{self.stats_path}")
            write_json_atomic(self.stats_path, self.stats())
        self.emit({"event": "logs", "bag": self.bag.path if self.bag is not None else "",
                   "stats": self.stats_path,
                   "guardian_pid": self.guardian.pid if self.guardian is not None else None})

    def _stats_flusher(self) -> None:
        """Rewrites the stats every ``stats_flush_s`` while the loop runs (a killed bridge
        leaves the last ones)."""
        while not self._stats_wake.wait(self.cfg.stats_flush_s):
            try:
                write_json_atomic(self.stats_path, self.stats())
            except (OSError, ValueError, RuntimeError) as exc:  # (a full disk must not stop it)
                log(f"stats flush to {self.stats_path} failed: {exc}")

    def attach(self, artifact) -> None:
        """The loaded (and warm) artifact: its controller runs from the next tick."""
        from jaxwheel.control.interface import ControlInput

        loaded = ChairGeometry(*(float(getattr(artifact.robot, k)) for k in ChairGeometry._fields))
        if loaded != self.robot:
            raise JaxwheelError(f"artifact {artifact.path}: robot parameters {loaded} differ from "
                                f"the manifest's {self.robot}")
        self._control_input = ControlInput
        self.artifact = artifact
        self.controller = artifact.controller
        self.mark("artifact_loaded")

    def _watch_compiles(self) -> None:
        """Count JAX tracing / compilation after start-up (there should be none: a compile in
        the loop is a deadline miss waiting to happen); kept in the stats."""
        import jax

        rec = self.record

        def on_duration(event: str, duration_s: float, **kwargs) -> None:
            if event.startswith("/jax/core/compile/"):
                rec.compile_events += 1
                if len(rec.compiles) < 50:
                    rec.compiles.append({"t": round(time.monotonic() - self.t0, 4),
                                         "event": event.rsplit("/", 1)[-1],
                                         "fun": str(kwargs.get("fun_name", "")),
                                         "ms": round(1e3 * duration_s, 3)})

        jax.monitoring.register_event_duration_secs_listener(on_duration)

    def _gc_setup(self) -> None:
        """Everything allocated during start-up (modules, JAX, the programs) is long-lived:
        freeze it, so that later collections only scan the objects made since (a full
        collection of the start-up heap takes ~0.1 s; freezing without one keeps start-up
        garbage, a few MB at most, for good)."""
        self.gc_monitor.install()
        if self.cfg.gc_freeze:
            gc.freeze()

    def _start_loop(self) -> None:
        """From start-up to the loop: GC, compile watch, switch interval, priorities."""
        self._gc_setup()
        self._watch_compiles()
        sys.setswitchinterval(self.cfg.switch_interval_s)
        if self.startup is not None:
            self.startup.restore()  # start-up is over (the real-time threads ignore nice)
        self.priorities.start_loop()
        if self.stats_path:
            self._stats_thread = threading.Thread(target=self._stats_flusher, name="stats",
                                                  daemon=True)
            self._stats_thread.start()
        self.mark("control_loop")
        self.emit({"event": "running", "t": time.monotonic() - self.t0})

    # ------------------------------------------------------------------ the loop
    def run(self) -> dict:
        if self.controller is None:
            raise JaxwheelError("Bridge.run: attach(artifact) first")
        if not self.io.threads:
            self.start_io()
        self._start_loop()
        timer = self.timer = LoopTimer(self.period, time.monotonic(), self.cfg.slow_cycle_fraction)
        sched, steal = ThreadSchedStat(), StealClock()
        steal_start = steal.read()
        try:
            self._loop(timer, sched, steal)
        finally:
            self.record.machine_steal_s = steal.read() - steal_start
            sched.close()
            steal.close()
            self.shutdown()
        return self.stats()

    def _loop(self, timer: LoopTimer, sched: ThreadSchedStat, steal: StealClock) -> None:
        cfg = self.cfg
        deadline_run = self.t0 + cfg.max_run_s if cfg.max_run_s > 0 else math.inf
        slow_after = cfg.slow_cycle_fraction * self.period
        next_status = time.monotonic() + cfg.status_interval_s if cfg.status_interval_s > 0 \
            else math.inf
        step = self.artifact.programs.get("step") if self.artifact is not None else None
        while self.running:
            done = self._cycle(timer, sched, steal, deadline_run, slow_after, step)
            if done is None:
                break  # max_run_s
            if done >= next_status:
                next_status += cfg.status_interval_s
                self.emit(self.status(done))

    def _cycle(self, timer: LoopTimer, sched: ThreadSchedStat, steal: StealClock,
               deadline_run: float, slow_after: float, step) -> float | None:
        """One tick: sleep to its scheduled time, run it, account for it. Returns when it
        ended, or None at ``deadline_run``."""
        cycle = self.cycle
        cycle.runqueue_wait0 = sched.read()[1]  # from before the sleep
        cycle.steal0 = steal.read()
        delay = timer.wait_time(time.monotonic())
        if delay > 0:
            self._sleeping = True
            try:
                time.sleep(delay)
            except StopNow:
                pass  # a stop signal: shut down now
            finally:
                self._sleeping = False
        start = time.monotonic()
        if start >= deadline_run or not self.running:
            return None
        scheduled = timer.begin(start)
        cycle.begin(start, scheduled, thread_cpu_and_switches(), self.gc_monitor.paused_s,
                    self.record.compile_events)
        self.control_tick(start, start - scheduled)
        if self.guardian is not None:
            self.guardian.beat()  # the loop ticks (no beat for heartbeat_timeout_s: hung)
        sent = cycle.sent
        done = time.monotonic()
        details = None
        if sent is not None and sent - scheduled > slow_after:
            cycle.finish(thread_cpu_and_switches(), sched.read()[1], steal.read(),
                         None if step is None else step.last_run_s, self.link.last_write_s,
                         self.gc_monitor.paused_s, self.record.compile_events)
            details = cycle.to_dict(self.t0)
        timer.end(sent, done, link_down=sent is None and not self.link.connected,
                  details=details)
        if details is not None:  # (a thread XLA started since?)
            self.priorities.recheck()
        return done

    # ------------------------------------------------------------------ reports, the way out
    def _frame(self) -> str:
        """The frame of paths and estimated poses: map once a correction came, else odom."""
        return "odom" if self.inputs.correction.time == -math.inf else "map"

    def fault(self) -> str:
        """Why the chair may not move now ("" = it may): a watchdog stop, a controller safe stop
        (until a new goal) or an uncertain pose (until re-localised)."""
        wd = self.watchdog
        if wd.faulted:
            return wd.stops[-1].reason if wd.stops else "watchdog"
        if self.goals.fault:
            return f"controller: {self.goals.fault}"
        return f"pose uncertain: {self.pose_uncertain}" if self.pose_uncertain else ""

    def status(self, now: float) -> dict:
        fault, odometry = self.fault(), self.inputs.odometry
        return {"event": "status", "t": now - self.t0,
                "pose": odometry.pose.tolist(),  # odom frame
                "pose_map": self._in_map(odometry).pose.tolist(),  # estimated
                # CLOCK_MONOTONIC of the data set 1 both poses are of (null: none yet)
                "pose_monotonic_s": odometry.time if odometry.time > -math.inf else None,
                "connected": self.link.connected, "faulted": bool(fault), "fault": fault,
                "goal_seq": self.inputs.goal.seq, "controller_status": self.goals.status,
                "pose_uncertain": bool(self.pose_uncertain),
                "commands": self.record.commands_sent, "stops": len(self.watchdog.stops),
                "corrupt_frames": self.link.parser.stats.corrupt_frames,
                "plans": self.record.plans, "arrived": self.record.arrived}

    def shutdown(self) -> None:
        """The way out: zero velocity and host control released, then the threads, the
        planner, the link and the bag closed."""
        self.request_stop()
        io = self.io
        released = False
        if self.link.connected:
            try:
                self.link.release()  # zero velocity + user control: the rider has the chair
                released = True
                self.link.stop_data_stream()
            except LinkError as exc:
                log(f"could not release host control: {exc}")
        if self.guardian is not None and (released or self.timer is None):
            self.guardian.released()  # stand down (no loop ran: nothing was ever commanded)
        elif self.guardian is not None:
            self.guardian.disarm()  # the loop ended; it stops the chair when we exit
        if released:
            log("stopped and released host control")
        self._stats_wake.set()
        if self._stats_thread is not None:
            self._stats_thread.join(timeout=5.0)  # (before the final stats are written)
        self.inputs.wake_planner.set()
        if io.scans is not None:
            io.scans.stop()
        if self.ros2 is not None:
            self.ros2.stop()
        if io.goal_socket is not None:
            io.goal_socket.close()
        for t in io.threads:
            t.join(timeout=2.0)
        self.planner.close()
        self.link.close()
        if self.bag is not None:
            self.bag.close()
        if self.guardian is not None:
            if self.guardian.problem:
                log(f"guardian: {self.guardian.problem}")
            self.guardian.close()

    def stats(self) -> dict:
        rec = self.record
        timer = self.timer or LoopTimer(self.period, 0.0)
        loop = timer.summary()
        slow = loop.pop("slow_cycles")
        stops = self.watchdog.stops
        return {
            "control_rate_hz": self.cfg.control_rate_hz,
            "duration_s": time.monotonic() - self.t0,
            # CLOCK_MONOTONIC of t = 0 in the records ("t" of slow cycles): lines them up with
            # system traces (perf -k CLOCK_MONOTONIC, ftrace)
            "t0_monotonic_s": self.t0,
            "loop_nice": self.cfg.loop_nice if self.priorities.loop_nice_applied else 0,
            **loop,
            "controller_latency_ms": percentiles(1e3 * np.asarray(rec.latencies, dtype=float)),
            "commands_sent": rec.commands_sent,
            "startup_to_first_command_s": rec.first_command_s,
            "startup_events_s": rec.startup,
            "artifact_load_s": self.artifact.load_s if self.artifact is not None else None,
            "stops": [s.as_dict() for s in stops],
            "stop_counts": _count([s.kind for s in stops]),
            "controller_status_counts": rec.statuses,
            "serial_opens": self.link.opens,
            "frames": self.link.parser.stats.as_dict(),
            "odometry_rejected": self.odo.rejected,  # implausible data set 1 samples
            "plans": rec.plans,
            "plan_failures": rec.plan_failures,
            "plan_ms": percentiles(rec.plan_ms),
            "arrived": rec.arrived,
            "goals_reached": self.goals.reached,
            "localization": self.localization.as_dict(self.cfg.localization.mode,
                                                      self.inputs.correction),
            "ros2": self.ros2.stats() if self.ros2 is not None else None,
            "events": self.events,  # goals, controller status changes, odometry (first 200)
            "startup_failed": rec.startup_failed,
            "final_pose": self.inputs.odometry.pose.tolist(),
            "bag_dropped": self.bag.dropped if self.bag is not None else 0,
            "bag_path": self.bag.path if self.bag is not None else "",
            "stop_reason": self.stop_reason,
            "guardian": None if self.guardian is None else {
                "pid": self.guardian.pid, "problem": self.guardian.problem},
            "gc": self.gc_monitor.summary(),
            "machine_steal_s_in_loop": round(rec.machine_steal_s, 2),
            "jax_compile_events_in_loop": rec.compile_events,
            "jax_compiles_in_loop": rec.compiles,
            "slow_cycles": slow,
        }


def _count(kinds) -> dict:
    out: dict[str, int] = {}
    for k in kinds:
        out[k] = out.get(k, 0) + 1
    return out
