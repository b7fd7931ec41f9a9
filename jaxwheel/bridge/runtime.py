"""``jaxwheel-bridge``: the exported controller driving a WHILL chair at control rate.

Threads (the control loop never waits on the others; values cross by atomic reference swaps):

- **control** (main thread): a monotonic-clock schedule at ``control_rate_hz``. Each tick asks
  the :class:`~jaxwheel.bridge.watchdog.Watchdog`; on any fault it sends zero velocity at once,
  otherwise it runs the deployed controller on the latest odometry, path and SDF and sends
  SET_VELOCITY. It measures period jitter, controller latency and deadline misses.
- **serial**: polls :class:`~jaxwheel.bridge.whill_link.WhillLink` (odometry from motor angles
  on every data set 1), and reopens the port every ``reconnect_interval_s`` after an error.
- **planner**: at ``plan_rate_hz`` inserts the new scans into the occupancy mapper, inflates,
  runs A* from the odometry pose to the goal and rebuilds the SDF for the controller.
- **scans**: a :class:`~jaxwheel.bridge.scan_link.ScanSubscriber`; **goals**: a UDP socket on
  loopback taking ``{"goal": [x, y, theta]}``; **bag**: writes the rosbag2 (MCAP) log from a
  queue so the control thread never blocks on disk.

SIGINT / SIGTERM: zero velocity, release host control (SET_JOYSTICK with the user-control
flag), stop the data stream, write the stats JSON, close the bag, exit 0.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import queue
import signal
import socket
import sys
import threading
import time
from collections import deque

import numpy as np

from jaxwheel.bridge.config import BridgeConfig, default_config_path, load_config
from jaxwheel.bridge.odometry import WheelOdometry
from jaxwheel.bridge.planner_worker import PlannerProcess, PlanRequest
from jaxwheel.bridge.scan_link import ScanMessage, ScanSubscriber
from jaxwheel.bridge.watchdog import Watchdog
from jaxwheel.bridge.whill_link import LinkError, WhillLink
from jaxwheel.errors import JaxwheelError

_PROCESS_START = time.monotonic()


def _percentiles(values, qs=(50, 99)) -> dict:
    if not values:
        return {f"p{q}": None for q in qs} | {"max": None, "n": 0}
    a = np.asarray(values, dtype=float)
    return {f"p{q}": float(np.percentile(a, q)) for q in qs} | {"max": float(a.max()),
                                                               "n": int(a.size)}


def log(msg: str) -> None:
    print(f"[bridge {time.monotonic() - _PROCESS_START:8.3f}] {msg}", file=sys.stderr, flush=True)


class BagLogger:
    """rosbag2 writes from a queue on their own thread (disk never stalls the control loop)."""

    def __init__(self, path: str, thread_init=None) -> None:
        from jaxwheel.io.rosbag import BagWriter

        self.thread_init = thread_init
        offset = time.time_ns() - time.monotonic_ns()
        self.writer = BagWriter(path, time_offset_ns=offset, overwrite=True).open()
        self.q: queue.Queue = queue.Queue(maxsize=10000)
        self.dropped = 0
        self._t = threading.Thread(target=self._run, name="bag", daemon=True)
        self._t.start()

    def put(self, method: str, *args) -> None:
        try:
            self.q.put_nowait((method, args))
        except queue.Full:
            self.dropped += 1

    def _run(self) -> None:
        if self.thread_init is not None:
            self.thread_init()  # lowest real-time priority: it blocks on disk without the GIL
        while True:
            item = self.q.get()
            if item is None:
                return
            method, args = item
            try:
                getattr(self.writer, method)(*args)
            except Exception as exc:  # noqa: BLE001 - a logging failure must not stop the chair
                self.dropped += 1
                log(f"bag write {method} failed: {exc}")

    def close(self) -> None:
        self.q.put(None)
        self._t.join(timeout=10)
        self.writer.close()


class Bridge:
    def __init__(self, cfg: BridgeConfig, artifact, planner: PlannerProcess,
                 out=sys.stdout) -> None:
        from jaxwheel.maps.grid import GridGeometry

        self.cfg = cfg
        self.artifact = artifact
        self.controller = artifact.controller
        self.robot = artifact.robot
        self.out = out
        self.t0 = time.monotonic()
        self.running = True
        self.period = cfg.period_s
        self.geometry = GridGeometry(cfg.map.resolution, tuple(cfg.map.origin), cfg.map_shape)
        self.planner = planner
        # Shared state (replaced whole, never mutated in place).
        self.odo = WheelOdometry(self.robot.wheel_radius, self.robot.tread, cfg.initial_pose)
        self.odom = (self.odo.pose.copy(), np.zeros(2))
        self.odom_time = -math.inf
        self.scan_time = -math.inf
        self.scans: deque = deque(maxlen=8)
        self.goal = np.asarray(cfg.goal, float) if cfg.goal else None
        self.goal_seq = 0
        self.plan_state = None  # (goal_seq, path (M, 3), sdf)
        self.plan_event = threading.Event()
        self.link_error = "not connected yet"
        self.link = WhillLink(cfg.port, self.robot.tread, cfg.stream_interval_ms,
                              cfg.serial_timeout_s, cfg.frame_stale_s, self._on_data_set_1)
        self.watchdog = Watchdog(cfg.watchdog, self.period, cfg.watchdog.scan_stale_s > 0, self.t0)
        self.bag = BagLogger(cfg.bag_path, lambda: self.set_realtime("bag", 2)) \
            if cfg.bag_path else None
        # Statistics.
        self.periods: list[float] = []
        self.lateness: list[float] = []
        self.latencies: list[float] = []
        self.deadline_misses = 0
        self.ticks = 0
        self.commands_sent = 0
        self.first_command_s: float | None = None
        self.reconnects = 0
        self.plans = 0
        self.plan_failures = 0
        self.plan_ms: list[float] = []
        self.arrived = False
        self.startup_failed = False
        self._stops_emitted = 0
        self.statuses: dict[str, int] = {}

    # ------------------------------------------------------------------ inputs
    def _on_data_set_1(self, ds, now: float) -> None:
        pose = self.odo.update(ds.right_angle, ds.left_angle, ds.right_speed_kmh, ds.left_speed_kmh)
        self.odom = (pose, self.odo.velocity.copy())
        first = self.odom_time == -math.inf
        self.odom_time = now
        if first:
            self.plan_event.set()
        if self.bag is not None:
            self.bag.put("write_odom", now, pose, self.odom[1])

    def _on_scan(self, msg: ScanMessage, now: float) -> None:
        self.scan_time = now
        self.scans.append((msg, self.odom[0].copy()))
        if self.bag is not None:
            self.bag.put("write_scan", now, msg.angle_min, msg.angle_increment, msg.ranges,
                         msg.range_min, msg.range_max)

    def set_goal(self, goal) -> None:
        goal = np.asarray(goal, dtype=float).reshape(3)
        if not np.all(np.isfinite(goal)):
            log(f"ignored non-finite goal {goal}")
            return
        self.goal = goal
        self.goal_seq += 1
        self.arrived = False
        self.plan_event.set()
        log(f"new goal {goal.round(3).tolist()}")

    # ------------------------------------------------------------------ threads
    def set_realtime(self, name: str, below: int) -> None:
        """SCHED_FIFO for the calling thread at realtime_priority - below (0 = off). Every
        bridge thread gets it: a normal-priority thread preempted while holding the GIL would
        otherwise stall the control thread (priority inversion through the GIL)."""
        prio = self.cfg.realtime_priority - below
        if self.cfg.realtime_priority <= 0:
            return
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(max(1, prio)))
            log(f"{name} thread: SCHED_FIFO priority {max(1, prio)}")
        except (OSError, AttributeError) as exc:
            log(f"{name} thread: realtime priority not granted ({exc}); normal scheduling")

    def serial_thread(self) -> None:
        self.set_realtime("serial", 0)
        while self.running:
            if not self.link.connected:
                try:
                    self.link.open()
                    self.odo.reset_reference()  # the chair's angles moved while we were away
                    self.reconnects += 1
                    self.link_error = ""
                    log(f"serial link open on {self.cfg.port}")
                except LinkError as exc:
                    self.link_error = str(exc)
                    time.sleep(self.cfg.watchdog.reconnect_interval_s)
                    continue
            try:
                self.link.poll()
            except LinkError as exc:
                self.link_error = str(exc)
                log(f"serial error: {exc}")

    def goal_thread(self, sock: socket.socket) -> None:
        self.set_realtime("goals", 1)
        sock.settimeout(0.2)
        while self.running:
            try:
                data, _ = sock.recvfrom(4096)
            except TimeoutError:
                continue
            except OSError:
                return
            try:
                self.set_goal(json.loads(data)["goal"])
            except (ValueError, KeyError, TypeError) as exc:
                log(f"ignored malformed goal message {data[:80]!r}: {exc}")

    def planner_thread(self) -> None:
        """Feeds the planner process (scans, pose, goal) and publishes its paths and SDFs."""
        from jaxwheel.maps.sdf import SignedDistanceField

        self.set_realtime("planner", 1)
        r = self.robot
        mount = (r.lidar_x, r.lidar_y, r.lidar_yaw)
        origin = np.asarray(self.geometry.origin, np.float32)
        resolution = np.float32(self.geometry.resolution)
        worker = self.planner
        next_t = time.monotonic()
        while self.running:
            self.plan_event.wait(max(0.0, next_t - time.monotonic()))
            self.plan_event.clear()
            if not self.running:
                return
            next_t = time.monotonic() + 1.0 / self.cfg.plan_rate_hz
            if self.odom_time == -math.inf:
                continue
            scans = []
            while self.scans:
                msg, pose = self.scans.popleft()
                c, s = math.cos(pose[2]), math.sin(pose[2])
                sensor = np.array([pose[0] + c * mount[0] - s * mount[1],
                                   pose[1] + s * mount[0] + c * mount[1], pose[2] + mount[2]])
                scans.append((msg.ranges, msg.angles, msg.range_min, msg.range_max, sensor))
            state = self.plan_state
            goal, seq = self.goal, self.goal_seq
            fresh = goal is not None and (state is None or state[0] != seq or state[1] is None)
            try:
                worker.send(PlanRequest(seq, goal, self.odom[0].copy(), scans, fresh))
                reply = None
                while reply is None and self.running:
                    reply = worker.poll_reply(0.2)
            except (EOFError, OSError, BrokenPipeError):
                log("planner process died: holding still")
                self.plan_state = (seq, None, None)
                return
            if reply is None:
                return
            sdf = SignedDistanceField(values=reply.sdf_values, origin=origin, resolution=resolution)
            if reply.error:
                self.plan_failures += 1
                log(f"planner: {reply.error}")
            elif reply.path is not None:
                self.plans += 1
                if self.bag is not None:
                    self.bag.put("write_path", "/plan", time.monotonic(), reply.path, "odom")
            self.plan_state = (reply.seq, reply.path, sdf)
            self.plan_ms.append(reply.plan_ms)
            if fresh:
                self.plan_event.set()  # the queued scans went in after planning: go again

    # ------------------------------------------------------------------ control
    def emit(self, obj: dict) -> None:
        try:
            self.out.write(json.dumps(obj) + "\n")
            self.out.flush()
        except (BrokenPipeError, ValueError):
            pass

    def send_zero(self) -> None:
        if self.link.connected:
            try:
                self.link.send_stop()
            except LinkError as exc:
                self.link_error = str(exc)

    def control_tick(self, now: float, lateness: float = 0.0) -> None:
        cfg = self.cfg
        starting = self.odom_time == -math.inf or (
            self.watchdog.scans_required and self.scan_time == -math.inf)
        if starting and not self.watchdog.stops:
            self.send_zero()  # starting: hold still until odometry (and scans) first arrive
            if now - self.t0 > cfg.startup_timeout_s:
                log(f"no odometry{' or scans' if self.watchdog.scans_required else ''} within "
                    f"startup_timeout_s={cfg.startup_timeout_s:g} s ({self.link_error}); exiting")
                self.startup_failed = True
                self.running = False
            return
        ok, kind, reason = self.watchdog.check(now, self.link.connected, self.link_error,
                                               self.odom_time, self.scan_time, lateness)
        if not ok:
            self.send_zero()
            if len(self.watchdog.stops) > self._stops_emitted:  # a new stop: log it once
                self._stops_emitted = len(self.watchdog.stops)
                stop = self.watchdog.stops[-1]
                log(f"STOP ({stop.kind}): {stop.reason}")
                self.emit({"event": "stop", **stop.as_dict()})
            return
        if kind == "resumed":
            log("inputs fresh again: resuming")
            self.emit({"event": "resumed", "t": now - self.t0})
            self.controller.reset()
        state = self.plan_state
        if self.goal is None or state is None or state[0] != self.goal_seq or state[1] is None:
            self.send_zero()  # no goal or no path for this goal yet: hold still
            return
        _, path, sdf = state
        from jaxwheel.control.interface import ControlInput

        pose, vel = self.odom
        start = time.perf_counter()
        out = self.controller.compute(ControlInput(pose=pose, velocity=vel, path=path,
                                                   goal=self.goal, sdf=sdf, time=now - self.t0))
        if cfg.debug_controller_delay_s > 0:
            time.sleep(cfg.debug_controller_delay_s)
        latency = time.perf_counter() - start
        self.latencies.append(latency)
        self.statuses[out.status] = self.statuses.get(out.status, 0) + 1
        command = np.asarray(out.command, dtype=float)
        if latency > cfg.watchdog.overrun_periods * self.period:
            self.watchdog.report("overrun", f"controller overrun: step took {1e3 * latency:.1f} ms "
                                            f"(> {cfg.watchdog.overrun_periods:g} periods)")
            self.send_zero()
            return
        if out.status == "nan" or not np.all(np.isfinite(command)):
            self.watchdog.report("nan", f"non-finite controller output ({out.message})")
            self.send_zero()
            return
        try:
            self.link.send_velocity(float(command[0]), float(command[1]))
        except LinkError as exc:
            self.link_error = str(exc)
            self.watchdog.report("serial", f"write failed: {exc}")
            return
        self.commands_sent += 1
        if self.first_command_s is None:
            self.first_command_s = time.monotonic() - _PROCESS_START
            self.emit({"event": "first_command", "startup_s": self.first_command_s})
        if self.bag is not None:
            self.bag.put("write_cmd_vel", now, float(command[0]), float(command[1]))
            if out.prediction is not None:
                self.bag.put("write_path", "/local_plan", now, np.asarray(out.prediction), "odom")
        if out.status == "arrived" and not self.arrived:
            self.arrived = True
            log(f"arrived: {out.message}")
            self.emit({"event": "arrived", "t": now - self.t0, "pose": pose.tolist()})
            if cfg.exit_on_arrival:
                self.running = False

    def run(self) -> dict:
        cfg = self.cfg
        threads = [threading.Thread(target=self.serial_thread, name="serial", daemon=True),
                   threading.Thread(target=self.planner_thread, name="planner", daemon=True)]
        sub = None
        if cfg.scan_port:
            sub = ScanSubscriber(cfg.scan_host, cfg.scan_port, self._on_scan,
                                 cfg.watchdog.reconnect_interval_s,
                                 thread_init=lambda: self.set_realtime("scans", 1))
        goal_sock = None
        if cfg.goal_port:
            goal_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            goal_sock.bind(("127.0.0.1" if cfg.goal_host == "localhost" else cfg.goal_host,
                            cfg.goal_port))
            threads.append(threading.Thread(target=self.goal_thread, args=(goal_sock,),
                                            name="goals", daemon=True))
        for t in threads:
            t.start()
        if sub is not None:
            sub.start()
        if self.goal is not None:
            self.plan_event.set()
        sys.setswitchinterval(cfg.switch_interval_s)
        self.set_realtime("control", 0)
        self.emit({"event": "running", "t": time.monotonic() - self.t0})
        deadline_run = self.t0 + cfg.max_run_s if cfg.max_run_s > 0 else math.inf
        next_tick = time.monotonic()
        prev_start = None
        next_status = next_tick + cfg.status_interval_s if cfg.status_interval_s > 0 else math.inf
        try:
            while self.running:
                delay = next_tick - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                start = time.monotonic()
                if start >= deadline_run:
                    break
                self.lateness.append(start - next_tick)
                if prev_start is not None:
                    self.periods.append(start - prev_start)
                prev_start = start
                self.ticks += 1
                self.control_tick(start, start - next_tick)
                done = time.monotonic()
                if done > next_tick + self.period:
                    self.deadline_misses += 1
                next_tick += self.period
                if next_tick < done:  # skip the ticks we missed, keep the phase
                    skipped = math.ceil((done - next_tick) / self.period)
                    next_tick += skipped * self.period
                if done >= next_status:
                    next_status += cfg.status_interval_s
                    self.emit(self.status(done))
        finally:
            self.shutdown(threads, sub, goal_sock)
        return self.stats()

    def status(self, now: float) -> dict:
        return {"event": "status", "t": now - self.t0, "pose": self.odom[0].tolist(),
                "connected": self.link.connected, "faulted": self.watchdog.faulted,
                "commands": self.commands_sent, "stops": len(self.watchdog.stops),
                "corrupt_frames": self.link.parser.stats.corrupt_frames,
                "plans": self.plans, "arrived": self.arrived}

    def shutdown(self, threads, sub, goal_sock) -> None:
        self.running = False
        if self.link.connected:
            try:
                self.link.release()  # zero velocity + user control: the rider has the chair
                self.link.stop_data_stream()
                log("stopped and released host control")
            except LinkError as exc:
                log(f"could not release host control: {exc}")
        self.plan_event.set()
        if sub is not None:
            sub.stop()
        if goal_sock is not None:
            goal_sock.close()
        for t in threads:
            t.join(timeout=2.0)
        self.planner.close()
        self.link.close()
        if self.bag is not None:
            self.bag.close()

    def stats(self) -> dict:
        period_err = [abs(p - self.period) * 1e3 for p in self.periods]
        elapsed = time.monotonic() - self.t0
        stats = {
            "control_rate_hz": self.cfg.control_rate_hz,
            "ticks": self.ticks,
            "duration_s": elapsed,
            "achieved_rate_hz": (len(self.periods) / sum(self.periods)) if self.periods else 0.0,
            "period_jitter_ms": _percentiles(period_err),
            "start_lateness_ms": _percentiles([1e3 * x for x in self.lateness]),
            "controller_latency_ms": _percentiles([1e3 * x for x in self.latencies]),
            "deadline_misses": self.deadline_misses,
            "commands_sent": self.commands_sent,
            "startup_to_first_command_s": self.first_command_s,
            "artifact_load_s": self.artifact.load_s,
            "stops": [s.as_dict() for s in self.watchdog.stops],
            "stop_counts": _count([s.kind for s in self.watchdog.stops]),
            "controller_status_counts": self.statuses,
            "serial_opens": self.link.opens,
            "frames": self.link.parser.stats.as_dict(),
            "plans": self.plans,
            "plan_failures": self.plan_failures,
            "plan_ms": _percentiles(self.plan_ms),
            "arrived": self.arrived,
            "startup_failed": self.startup_failed,
            "final_pose": self.odom[0].tolist(),
            "bag_dropped": self.bag.dropped if self.bag is not None else 0,
        }
        return stats


def _count(kinds) -> dict:
    out: dict[str, int] = {}
    for k in kinds:
        out[k] = out.get(k, 0) + 1
    return out


def start_planner(cfg: BridgeConfig) -> PlannerProcess:
    """The planner child process, with the artifact's robot (read from its manifest; the
    manifest's checksums are verified by load_artifact before anything moves)."""
    from jaxwheel.maps.grid import GridGeometry

    robot = None
    try:
        with open(os.path.join(cfg.artifact, "manifest.json")) as f:
            robot = json.load(f).get("robot")
    except (OSError, ValueError):
        pass  # load_artifact reports the problem
    planner_node = None
    if cfg.planner_yaml:
        from omegaconf import OmegaConf

        if not os.path.isfile(cfg.planner_yaml):
            raise JaxwheelError(f"planner_yaml {cfg.planner_yaml}: file not found")
        node = OmegaConf.load(cfg.planner_yaml)
        node.pop("defaults", None)
        planner_node = OmegaConf.to_container(node)
    geometry = GridGeometry(cfg.map.resolution, tuple(cfg.map.origin), cfg.map_shape)
    return PlannerProcess(geometry, cfg.map.prior_map_yaml, robot, planner_node, cfg.xla_threads)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="jaxwheel-bridge",
                                 description="Run the exported controller on a WHILL chair.")
    ap.add_argument("--config", default=default_config_path("bridge"))
    ap.add_argument("overrides", nargs="*", help="key=value config overrides, e.g. port=/dev/ttyUSB0")
    args = ap.parse_args(argv)
    try:
        cfg = load_config(BridgeConfig, args.config, args.overrides)
        if not cfg.port:
            raise JaxwheelError("port: give the serial device or the simulator's pty (port=...)")
        from jaxwheel.config import set_thread_env

        set_thread_env(cfg.xla_threads)  # before JAX starts its CPU client
        planner = start_planner(cfg)  # starts while the artifact loads
        import jax

        jax.config.update("jax_cpu_enable_async_dispatch", cfg.cpu_async_dispatch)
        from jaxwheel.bridge.export import load_artifact

        artifact = load_artifact(cfg.artifact, control_rate_hz=cfg.control_rate_hz,
                                 sdf_shape=cfg.map_shape, warm_up=True)
        log(f"artifact {cfg.artifact} loaded and warm in {artifact.load_s:.2f} s")
        problem = planner.wait_ready(cfg.startup_timeout_s)
        if problem:
            planner.close()
            raise JaxwheelError(f"planner process: {problem}")
        bridge = Bridge(cfg, artifact, planner)
    except JaxwheelError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2

    def stop(signum, frame):
        log(f"signal {signal.Signals(signum).name}: stopping")
        bridge.running = False

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    stats = bridge.run()
    if cfg.stats_path:
        os.makedirs(os.path.dirname(os.path.abspath(cfg.stats_path)), exist_ok=True)
        with open(cfg.stats_path, "w") as f:
            json.dump(stats, f, indent=2)
    bridge.emit({"event": "exit", "stats": cfg.stats_path})
    return 1 if bridge.startup_failed else 0


if __name__ == "__main__":
    sys.exit(main())
