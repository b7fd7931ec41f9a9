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

Start-up runs in parallel: the manifest is verified first (no JAX), then the planner process
is spawned and the serial, scan, goal and planner-feeder threads start, all while the main
thread imports JAX and loads and warms the artifact's programs; the control loop starts when
the controller is warm and sends the first command at the first tick that has a plan.

Timing: tick ``k`` is scheduled at ``s_0 + k / control_rate_hz`` on the monotonic clock; a
deadline miss is a tick whose command is not written within its period (see
:mod:`jaxwheel.bridge.timing`). After start-up the garbage collector's heap is frozen
(``gc_freeze``) so that collections only scan the few objects made per cycle; cycles slower than
``slow_cycle_fraction`` periods are recorded with their phase timings in the stats.

SIGINT / SIGTERM: zero velocity, release host control (SET_JOYSTICK with the user-control
flag), stop the data stream, write the stats JSON, close the bag, exit 0.
"""

from __future__ import annotations

import argparse
import gc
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

# Start-up priority (``startup_nice``), raised before the heavy imports when run as
# ``python -m jaxwheel.bridge.runtime`` (numpy and omegaconf take 0.15-0.5 s on a loaded
# machine); main() then applies the configured value, and the loop restores these originals.
DEFAULT_STARTUP_NICE = -10  # = BridgeConfig.startup_nice's default


def _autogroup_path() -> str | None:
    try:
        with open("/proc/sys/kernel/sched_autogroup_enabled") as f:
            if f.read().strip() == "0":
                return None
    except OSError:
        pass
    return "/proc/self/autogroup" if os.path.exists("/proc/self/autogroup") else None


def _read_autogroup_nice() -> int | None:
    path = _autogroup_path()
    try:
        with open(path) as f:  # "/autogroup-154 nice 0"
            return int(f.read().split("nice")[1])
    except (TypeError, OSError, IndexError, ValueError):
        return None


def _set_autogroup_nice(value: int | None) -> None:
    """With scheduler autogroups (CPU time is shared between sessions first, then between the
    threads of a session), the nice of this session's group; raises OSError if refused."""
    path = _autogroup_path()
    if path is not None and value is not None:
        with open(path, "w") as f:
            f.write(f"{int(value)}\n")


def _set_startup_nice(value: int, autogroup: int | None) -> None:
    """This thread's nice (inherited by the threads and the planner process started later)
    and the session's autogroup nice; raises OSError if refused."""
    os.setpriority(os.PRIO_PROCESS, 0, value)
    _set_autogroup_nice(autogroup)


_NICE_BEFORE_STARTUP = (os.getpriority(os.PRIO_PROCESS, 0), _read_autogroup_nice())
_startup_nice_applied = False
if __name__ == "__main__":
    try:
        _set_startup_nice(DEFAULT_STARTUP_NICE, DEFAULT_STARTUP_NICE)
        _startup_nice_applied = True
    except OSError:
        pass  # main() reports it

import numpy as np  # noqa: E402

from jaxwheel.bridge.config import BridgeConfig, default_config_path, load_config  # noqa: E402
from jaxwheel.bridge.manifest import ChairGeometry  # noqa: E402
from jaxwheel.bridge.odometry import WheelOdometry  # noqa: E402
from jaxwheel.bridge.planner_worker import PlannerProcess, PlanRequest  # noqa: E402
from jaxwheel.bridge.scan_link import ScanMessage, ScanSubscriber  # noqa: E402
from jaxwheel.bridge.timing import (  # noqa: E402
    GcMonitor,
    LoopTimer,
    StealClock,
    ThreadSchedStat,
    native_threads,
    percentiles,
    renice_threads,
    set_fifo,
    thread_cpu_and_switches,
)
from jaxwheel.bridge.watchdog import Watchdog  # noqa: E402
from jaxwheel.bridge.whill_link import LinkError, WhillLink  # noqa: E402
from jaxwheel.errors import JaxwheelError  # noqa: E402


def _process_start_monotonic() -> float:
    """When this process was started (exec), on the monotonic clock (10 ms resolution, from
    /proc); the module's import time where /proc is unavailable."""
    now = time.monotonic()
    try:
        with open("/proc/self/stat") as f:
            start_ticks = int(f.read().rsplit(")", 1)[1].split()[19])
        age = time.clock_gettime(time.CLOCK_BOOTTIME) - start_ticks / os.sysconf("SC_CLK_TCK")
        return now - age if 0 <= age < 3600 else now
    except (OSError, ValueError, IndexError, AttributeError):
        return now


_PROCESS_START = _process_start_monotonic()
_MODULE_LOADED = time.monotonic()


# XLA:CPU runs a program on threads of its own while the calling thread waits: its Eigen pool
# and unnamed runtime threads (they show as "python"). All of them get the control thread's
# real-time priority, or the step waits behind other processes' time slices (measured: p99
# 29 ms -> 8.5 ms under a load average of 3.4 when the unnamed ones are included). Its LLVM
# compile threads are left alone (they only work at start-up).
NOT_REALTIME_THREADS = ("llvm-worker",)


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
    """The bridge's threads and state. Start-up: ``Bridge(cfg, chair, planner)``,
    :meth:`start_io` (serial, scans, goals, planner feeder), :meth:`attach` the loaded
    artifact, then :meth:`run` (the control loop; returns the stats)."""

    def __init__(self, cfg: BridgeConfig, chair: ChairGeometry, planner: PlannerProcess,
                 out=sys.stdout) -> None:
        self.cfg = cfg
        self.artifact = None
        self.controller = None
        self.robot = chair
        self.out = out
        self.t0 = time.monotonic()
        self.running = True
        self.period = cfg.period_s
        self.planner = planner
        self.planner_problem = ""
        self.startup: dict[str, float] = {}  # event -> seconds since the process started
        self.mark("bridge_created")
        # Shared state (replaced whole, never mutated in place).
        self.odo = WheelOdometry(self.robot.wheel_radius, self.robot.tread, cfg.initial_pose,
                                 max_wheel_speed=cfg.odometry_max_wheel_speed_mps,
                                 min_interval=1e-3 * cfg.stream_interval_ms)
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
        self.timer: LoopTimer | None = None
        self.gc_monitor = GcMonitor()
        self.latencies: list[float] = []
        self.commands_sent = 0
        self._sent: float | None = None  # when this tick's command was written
        self._last_sdf = None
        self._threads: list[threading.Thread] = []
        self._sub: ScanSubscriber | None = None
        self._goal_sock: socket.socket | None = None
        self._realtime_tids: set[int] = set()
        self._niced_tids: set[int] = set()  # control-path threads at loop_nice
        self._serial_tid: int | None = None
        self.loop_nice_applied: bool | None = None  # None: loop_nice = 0 (not asked for)
        self.machine_steal_s = 0.0  # hypervisor steal (all CPUs) while the loop ran
        self.compile_events = 0  # JAX trace/lower/compile events once the loop runs
        self.compiles: list[dict] = []
        self.first_command_s: float | None = None
        self.reconnects = 0
        self.plans = 0
        self.plan_failures = 0
        self.plan_ms: list[float] = []
        self.arrived = False
        self.startup_failed = False
        self._stops_emitted = 0
        self.statuses: dict[str, int] = {}

    def mark(self, event: str) -> None:
        """Record a start-up event (first occurrence only), in seconds since the process
        started."""
        if event not in self.startup:
            self.startup[event] = round(time.monotonic() - _PROCESS_START, 4)

    # ------------------------------------------------------------------ inputs
    def _on_data_set_1(self, ds, now: float) -> None:
        pose = self.odo.update(ds.right_angle, ds.left_angle, ds.right_speed_kmh, ds.left_speed_kmh,
                               now)
        self.odom = (pose, self.odo.velocity.copy())
        first = self.odom_time == -math.inf
        self.odom_time = now
        if first:
            self.mark("first_odometry")
            self.plan_event.set()
        if self.bag is not None:
            self.bag.put("write_odom", now, pose, self.odom[1])

    def _on_scan(self, msg: ScanMessage, now: float) -> None:
        if self.scan_time == -math.inf:
            self.mark("first_scan")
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
            set_fifo(0, max(1, prio))
            log(f"{name} thread: SCHED_FIFO priority {max(1, prio)}")
        except (OSError, AttributeError) as exc:
            log(f"{name} thread: realtime priority not granted ({exc}); normal scheduling")

    def realtime_runtime_threads(self) -> int:
        """SCHED_FIFO at realtime_priority for the native threads of JAX/XLA (every thread of
        the process that is not a Python thread, which set their own priorities, nor a compile
        thread). Idempotent; returns how many threads were newly set."""
        if self.cfg.realtime_priority <= 0:
            return 0
        prio = max(1, self.cfg.realtime_priority)
        python_threads = {t.native_id for t in threading.enumerate()}
        todo = [(tid, name) for tid, name in native_threads(("",))
                if tid not in python_threads and tid not in self._realtime_tids
                and not any(part in name for part in NOT_REALTIME_THREADS)]
        try:
            for tid, _ in todo:
                set_fifo(tid, prio)
                self._realtime_tids.add(tid)
        except OSError as exc:
            log(f"JAX/XLA threads: realtime priority not granted ({exc})")
            return 0
        if todo:
            log(f"JAX/XLA threads: SCHED_FIFO priority {prio} for {len(todo)} "
                f"({', '.join(sorted({n for _, n in todo}))})")
        return len(todo)

    def prioritize_control_path(self) -> int:
        """``loop_nice`` for the control path: the calling (control) thread, the serial reader
        (odometry) and XLA's runtime threads (the exported program runs on them while the
        control thread waits), plus the session's autogroup. Idempotent (XLA may start threads
        later); returns how many threads were newly set.

        Why: at nice 0 the control thread and XLA's thread wait behind other processes' time
        slices: on the 2-core development VM some slow cycles (runqueue waits of tens of ms) had
        another session's two compute threads, the planner and the simulator on both cores
        (perf). Most of its slow cycles are the VM losing its vCPUs, which no priority helps
        (docs/bridge.md, Timing). A nice value only weights the fair scheduler, so unlike
        SCHED_FIFO it cannot starve the chair simulator or the planner."""
        nice = self.cfg.loop_nice
        if nice == 0 or self.loop_nice_applied is False:  # off, or refused once already
            return 0
        python_threads = {t.native_id for t in threading.enumerate()}
        tids = [tid for tid, name in native_threads(("",))
                if tid not in python_threads
                and not any(part in name for part in NOT_REALTIME_THREADS)]
        tids.append(threading.get_native_id())
        if self._serial_tid is not None:
            tids.append(self._serial_tid)
        todo = [tid for tid in tids if tid not in self._niced_tids]
        try:
            if self.loop_nice_applied is None:
                _set_autogroup_nice(nice)
            for tid in todo:
                try:
                    os.setpriority(os.PRIO_PROCESS, tid, nice)
                except ProcessLookupError:  # the thread ended meanwhile
                    continue
                self._niced_tids.add(tid)
        except OSError as exc:
            if self.loop_nice_applied is None:
                log(f"loop_nice={nice} not granted ({exc}); normal priority")
            self.loop_nice_applied = False
            return 0
        if self.loop_nice_applied is None:
            log(f"control path at nice {nice}: {len(todo)} threads and the session")
        self.loop_nice_applied = True
        return len(todo)

    def serial_thread(self) -> None:
        self._serial_tid = threading.get_native_id()
        self.set_realtime("serial", 0)
        while self.running:
            if not self.link.connected:
                try:
                    self.link.open()
                    self.odo.reset_reference()  # the chair's angles moved while we were away
                    self.reconnects += 1
                    self.link_error = ""
                    self.mark("serial_open")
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
        self.set_realtime("planner", 1)
        r = self.robot
        mount = (r.lidar_x, r.lidar_y, r.lidar_yaw)
        origin = np.asarray(self.cfg.map.origin, np.float32)
        resolution = np.float32(self.cfg.map.resolution)
        worker = self.planner
        problem = worker.wait_ready(self.cfg.startup_timeout_s)
        if problem:
            self.planner_problem = problem
            log(f"planner process: {problem}; exiting")
            self.running = False
            return
        self.mark("planner_ready")
        from jaxwheel.maps.sdf import SignedDistanceField  # (imports JAX: after the main thread)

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
                self.mark("first_plan")
                if self.bag is not None:
                    self.bag.put("write_path", "/plan", time.monotonic(), reply.path, "odom")
            self.plan_state = (reply.seq, reply.path, sdf)
            self.plan_ms.append(reply.plan_ms)
            if fresh and reply.path is not None:
                self.plan_event.set()  # the queued scans went in after planning: go again
            # (after a failed plan the next try waits for the plan clock: asking again at once
            # would plan back to back for as long as no path exists, on the chair PC's CPUs)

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
                self._sent = time.monotonic()
            except LinkError as exc:
                self.link_error = str(exc)

    def control_tick(self, now: float, lateness: float = 0.0) -> None:
        """One tick: a zero (starting, fault, no plan) or the controller's command, written at
        once; the write time is left in ``self._sent`` (None: nothing could be written)."""
        cfg = self.cfg
        starting = self.odom_time == -math.inf or (
            self.watchdog.scans_required and self.scan_time == -math.inf)
        if not starting and self.commands_sent == 0 and not self.watchdog.stops:
            # Nothing has moved yet: inputs that went stale while the bridge was starting (the
            # artifact loading) mean "wait for fresh ones", not a stop.
            starting = now - self.odom_time > self.watchdog.odom_limit_s or (
                self.watchdog.scans_required and now - self.scan_time > cfg.watchdog.scan_stale_s)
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
        pose, vel = self.odom
        self._new_sdf = sdf is not self._last_sdf  # the controller packs a new map this tick
        self._last_sdf = sdf
        start = time.monotonic()
        out = self.controller.compute(self._control_input(pose=pose, velocity=vel, path=path,
                                                          goal=self.goal, sdf=sdf,
                                                          time=now - self.t0))
        if cfg.debug_controller_delay_s > 0:
            time.sleep(cfg.debug_controller_delay_s)
        end = time.monotonic()
        latency = end - start
        self._latency = latency
        self._controller_window = (start, end)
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
            self._sent = time.monotonic()
        except LinkError as exc:
            self.link_error = str(exc)
            self.watchdog.report("serial", f"write failed: {exc}")
            return
        self.commands_sent += 1
        if self.first_command_s is None:
            self.first_command_s = self._sent - _PROCESS_START
            self.mark("first_command")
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

    def start_io(self) -> None:
        """Serial link, scan subscriber, goal socket and planner feeder: these run while the
        artifact loads (nothing is commanded before the control loop starts)."""
        cfg = self.cfg
        self._threads = [threading.Thread(target=self.serial_thread, name="serial", daemon=True),
                         threading.Thread(target=self.planner_thread, name="planner",
                                          daemon=True)]
        if cfg.scan_port:
            self._sub = ScanSubscriber(cfg.scan_host, cfg.scan_port, self._on_scan,
                                       cfg.watchdog.reconnect_interval_s,
                                       thread_init=lambda: self.set_realtime("scans", 1))
        if cfg.goal_port:
            self._goal_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._goal_sock.bind(("127.0.0.1" if cfg.goal_host == "localhost" else cfg.goal_host,
                                  cfg.goal_port))
            self._threads.append(threading.Thread(target=self.goal_thread,
                                                  args=(self._goal_sock,), name="goals",
                                                  daemon=True))
        for t in self._threads:
            t.start()
        if self._sub is not None:
            self._sub.start()
        if self.goal is not None:
            self.plan_event.set()
        self.mark("io_started")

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

        def on_duration(event: str, duration_s: float, **kwargs) -> None:
            if event.startswith("/jax/core/compile/"):
                self.compile_events += 1
                if len(self.compiles) < 50:
                    self.compiles.append({"t": round(time.monotonic() - self.t0, 4),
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

    def run(self) -> dict:
        cfg = self.cfg
        if self.controller is None:
            raise JaxwheelError("Bridge.run: attach(artifact) first")
        if not self._threads:
            self.start_io()
        self._gc_setup()
        self._watch_compiles()
        sys.setswitchinterval(cfg.switch_interval_s)
        if _startup_nice_applied:
            try:  # start-up is over (the real-time threads ignore nice)
                renice_threads(_NICE_BEFORE_STARTUP[0])
                _set_startup_nice(_NICE_BEFORE_STARTUP[0], _NICE_BEFORE_STARTUP[1])
            except OSError:
                pass
        self.prioritize_control_path()
        self.set_realtime("control", 0)
        self.realtime_runtime_threads()
        self.mark("control_loop")
        self.emit({"event": "running", "t": time.monotonic() - self.t0})
        deadline_run = self.t0 + cfg.max_run_s if cfg.max_run_s > 0 else math.inf
        timer = self.timer = LoopTimer(self.period, time.monotonic(), cfg.slow_cycle_fraction)
        slow_after = cfg.slow_cycle_fraction * self.period
        next_status = time.monotonic() + cfg.status_interval_s if cfg.status_interval_s > 0 \
            else math.inf
        gcm = self.gc_monitor
        step = self.artifact.programs.get("step") if self.artifact is not None else None
        sched, steal = ThreadSchedStat(), StealClock()
        steal_start = steal.read()
        try:
            while self.running:
                _, waited0 = sched.read()  # runqueue wait, from before the sleep
                stolen0 = steal.read()
                delay = timer.wait_time(time.monotonic())
                if delay > 0:
                    time.sleep(delay)
                start = time.monotonic()
                if start >= deadline_run:
                    break
                scheduled = timer.begin(start)
                cpu0, switches0, faults0 = thread_cpu_and_switches()
                gc0 = gcm.paused_s
                compiles0 = self.compile_events
                self._sent = None
                self._latency = None
                self._new_sdf = False
                self.control_tick(start, start - scheduled)
                sent = self._sent
                done = time.monotonic()
                details = None
                if sent is not None and sent - scheduled > slow_after:
                    cpu1, switches1, faults1 = thread_cpu_and_switches()
                    details = {
                        "t": round(start - self.t0, 4),
                        "wake_late_ms": round(1e3 * (start - scheduled), 3),
                        "controller_ms": None if self._latency is None
                        else round(1e3 * self._latency, 3),
                        "to_controller_ms": None if self._latency is None
                        else round(1e3 * (self._controller_window[0] - start), 3),
                        "controller_to_sent_ms": None if self._latency is None
                        else round(1e3 * (sent - self._controller_window[1]), 3),
                        "xla_run_ms": None if self._latency is None or step is None
                        else round(1e3 * step.last_run_s, 3),
                        "thread_cpu_ms": round(1e3 * (cpu1 - cpu0), 3),
                        # runnable but not running (preempted / throttled), wake-up included
                        "runqueue_wait_ms": round(1e3 * (sched.read()[1] - waited0), 3),
                        "machine_steal_ms": round(1e3 * (steal.read() - stolen0), 1),
                        "involuntary_switches": switches1 - switches0,
                        "major_page_faults": faults1 - faults0,
                        "serial_write_ms": round(1e3 * self.link.last_write_s, 3),
                        "gc_ms": round(1e3 * (gcm.paused_s - gc0), 3),
                        "jax_compile_events": self.compile_events - compiles0,
                        "new_sdf": self._new_sdf,
                    }
                timer.end(sent, done, link_down=sent is None and not self.link.connected,
                          details=details)
                if details is not None:  # (a thread XLA started since?)
                    self.prioritize_control_path()
                    self.realtime_runtime_threads()
                if done >= next_status:
                    next_status += cfg.status_interval_s
                    self.emit(self.status(done))
        finally:
            self.machine_steal_s = steal.read() - steal_start
            sched.close()
            steal.close()
            self.shutdown()
        return self.stats()

    def status(self, now: float) -> dict:
        return {"event": "status", "t": now - self.t0, "pose": self.odom[0].tolist(),
                "connected": self.link.connected, "faulted": self.watchdog.faulted,
                "commands": self.commands_sent, "stops": len(self.watchdog.stops),
                "corrupt_frames": self.link.parser.stats.corrupt_frames,
                "plans": self.plans, "arrived": self.arrived}

    def shutdown(self) -> None:
        self.running = False
        threads, sub, goal_sock = self._threads, self._sub, self._goal_sock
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
        elapsed = time.monotonic() - self.t0
        timer = self.timer or LoopTimer(self.period, 0.0)
        loop = timer.summary()
        slow = loop.pop("slow_cycles")
        stats = {
            "control_rate_hz": self.cfg.control_rate_hz,
            "duration_s": elapsed,
            # CLOCK_MONOTONIC of t = 0 in the records ("t" of slow cycles): lines them up with
            # system traces (perf -k CLOCK_MONOTONIC, ftrace)
            "t0_monotonic_s": self.t0,
            "loop_nice": self.cfg.loop_nice if self.loop_nice_applied else 0,
            **loop,
            "controller_latency_ms": percentiles([1e3 * x for x in self.latencies]),
            "commands_sent": self.commands_sent,
            "startup_to_first_command_s": self.first_command_s,
            "startup_events_s": self.startup,
            "artifact_load_s": self.artifact.load_s if self.artifact is not None else None,
            "stops": [s.as_dict() for s in self.watchdog.stops],
            "stop_counts": _count([s.kind for s in self.watchdog.stops]),
            "controller_status_counts": self.statuses,
            "serial_opens": self.link.opens,
            "frames": self.link.parser.stats.as_dict(),
            "odometry_rejected": self.odo.rejected,  # implausible data set 1 samples
            "plans": self.plans,
            "plan_failures": self.plan_failures,
            "plan_ms": percentiles(self.plan_ms),
            "arrived": self.arrived,
            "startup_failed": self.startup_failed,
            "final_pose": self.odom[0].tolist(),
            "bag_dropped": self.bag.dropped if self.bag is not None else 0,
            "gc": self.gc_monitor.summary(),
            "machine_steal_s_in_loop": round(self.machine_steal_s, 2),
            "jax_compile_events_in_loop": self.compile_events,
            "jax_compiles_in_loop": self.compiles,
            "slow_cycles": slow,
        }
        return stats


def _count(kinds) -> dict:
    out: dict[str, int] = {}
    for k in kinds:
        out[k] = out.get(k, 0) + 1
    return out


def start_planner(cfg: BridgeConfig, robot_node: dict | None) -> PlannerProcess:
    """The planner child process, with the artifact's robot parameters (from its verified
    manifest). Nothing here imports JAX: the child starts at once."""
    planner_node = None
    if cfg.planner_yaml:
        from omegaconf import OmegaConf

        if not os.path.isfile(cfg.planner_yaml):
            raise JaxwheelError(f"planner_yaml {cfg.planner_yaml}: file not found")
        node = OmegaConf.load(cfg.planner_yaml)
        node.pop("defaults", None)
        planner_node = OmegaConf.to_container(node)
    geometry = (cfg.map.resolution, tuple(cfg.map.origin), cfg.map_shape)
    return PlannerProcess(geometry, cfg.map.prior_map_yaml, robot_node, planner_node,
                          cfg.xla_threads, cfg.planner_nice, cfg.blocked_check_m)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="jaxwheel-bridge",
                                 description="Run the exported controller on a WHILL chair.")
    ap.add_argument("--config", default=default_config_path("bridge"))
    ap.add_argument("overrides", nargs="*", help="key=value config overrides, e.g. port=/dev/ttyUSB0")
    args = ap.parse_args(argv)
    bridge = None
    try:
        cfg = load_config(BridgeConfig, args.config, args.overrides)
        if not cfg.port:
            raise JaxwheelError("port: give the serial device or the simulator's pty (port=...)")
        from jaxwheel.bridge.manifest import check_expectations, read_manifest
        from jaxwheel.config import set_thread_env

        set_thread_env(cfg.xla_threads)  # before JAX starts its CPU client
        global _startup_nice_applied
        try:  # (0 = unchanged: back to the values from before an early raise)
            if cfg.startup_nice != 0:
                _set_startup_nice(cfg.startup_nice, cfg.startup_nice)
                _startup_nice_applied = True
            elif _startup_nice_applied:
                _set_startup_nice(*_NICE_BEFORE_STARTUP)
                _startup_nice_applied = False
        except OSError as exc:
            log(f"startup_nice={cfg.startup_nice} not granted ({exc}); normal priority")
        # Verified before anything starts; JAX is not imported yet.
        manifest = read_manifest(cfg.artifact)
        check_expectations(manifest, cfg.artifact, cfg.control_rate_hz, cfg.map_shape)
        chair = ChairGeometry.from_manifest(manifest, cfg.artifact)
        planner = start_planner(cfg, manifest.get("robot"))  # imports while the artifact loads
        bridge = Bridge(cfg, chair, planner)
        bridge.mark("planner_spawned")

        def stop(signum, frame):
            log(f"signal {signal.Signals(signum).name}: stopping")
            bridge.running = False

        signal.signal(signal.SIGINT, stop)  # from here on a signal ends in a stopped chair
        signal.signal(signal.SIGTERM, stop)
        bridge.start_io()
        import jax

        jax.config.update("jax_cpu_enable_async_dispatch", cfg.cpu_async_dispatch)
        bridge.mark("jax_imported")
        from jaxwheel.bridge.export import load_artifact

        artifact = load_artifact(cfg.artifact, control_rate_hz=cfg.control_rate_hz,
                                 sdf_shape=cfg.map_shape, warm_up=True, manifest=manifest)
        log(f"artifact {cfg.artifact} loaded and warm in {artifact.load_s:.2f} s")
        bridge.attach(artifact)
        if bridge.planner_problem:
            raise JaxwheelError(f"planner process: {bridge.planner_problem}")
    except JaxwheelError as exc:
        print(f"error: {exc}", file=sys.stderr)
        if bridge is not None:
            bridge.shutdown()
        return 2
    stats = bridge.run()
    if cfg.stats_path:
        os.makedirs(os.path.dirname(os.path.abspath(cfg.stats_path)), exist_ok=True)
        with open(cfg.stats_path, "w") as f:
            json.dump(stats, f, indent=2)
    bridge.emit({"event": "exit", "stats": cfg.stats_path})
    if bridge.planner_problem:
        print(f"error: planner process: {bridge.planner_problem}", file=sys.stderr)
        return 2
    return 1 if bridge.startup_failed else 0


if __name__ == "__main__":
    sys.exit(main())
