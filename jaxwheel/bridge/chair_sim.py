"""``jaxwheel-chair-sim``: a WHILL Model CR/CR2 played on a pseudo-terminal, with a true world.

The process opens a pty (``os.openpty``), prints the slave's path as the **first line of
stdout** and a JSON line with the scan port next, then serves the real protocol
(:mod:`jaxwheel.bridge.protocol`, reference.md section 4) on the master side:

- SET_POWER on -> the 0x52 reply; START (data set 1, interval) -> data set 1 every interval with
  motor angles and speeds from its own unicycle integration (right motor angle decreasing when
  driving forward, as reference.md says); STOP ends the stream.
- SET_VELOCITY / SET_JOYSTICK with the host-control flag set the target (v, w), clipped to the
  chair's limits and reached with its accelerations; the user-control flag releases the host.
  No motion command for ``command_timeout_s`` -> the chair brakes to zero.
- Scans of the true map (``jaxwheel.maps.lidar.raycast`` from the LiDAR mount) go to every TCP
  client of ``scan_host:scan_port`` (loopback only) in the format of
  :mod:`jaxwheel.bridge.scan_link`.

Faults are injected by lines on stdin (each answered by a JSON line on stdout):
``status`` | ``disconnect SECONDS`` (close the pty, open a new one later; with ``link_path`` the
symlink follows) | ``freeze SECONDS`` (no data frames) | ``stall SECONDS`` (the wheels are
blocked: commands are taken, the chair does not move) | ``scans off`` / ``scans on`` |
``corrupt PROBABILITY`` | ``garbage`` (one burst of bad-checksum, truncated and wrong-length
frames) | ``quit``.
"""

from __future__ import annotations

import argparse
import errno
import json
import math
import os
import select
import signal
import sys
import time
import tty

import numpy as np

from jaxwheel.bridge import protocol as P
from jaxwheel.bridge.config import ChairSimConfig, default_config_path, load_config
from jaxwheel.bridge.scan_link import CloudMessage, ScanMessage, ScanPublisher
from jaxwheel.errors import JaxwheelError
from jaxwheel.maps.grid import OccupancyGrid
from jaxwheel.robot.params import WheelchairParams


def _ramp(current: float, target: float, accel: float, decel: float, dt: float) -> float:
    """Move ``current`` towards ``target``; speeding up (away from 0) uses accel, else decel."""
    delta = target - current
    speeding_up = abs(target) > abs(current) and target * current >= 0
    step = (accel if speeding_up else decel) * dt
    return target if abs(delta) <= step else current + math.copysign(step, delta)


class ChairModel:
    """The chair's physics and command handling, independent of the pty (unit-testable)."""

    def __init__(self, cfg: ChairSimConfig, world: OccupancyGrid, robot: WheelchairParams,
                 now: float = 0.0) -> None:
        self.cfg = cfg
        self.world = world
        self.robot = robot
        self.occ = world.occupied_mask()
        self.pose = np.array(cfg.start_pose, dtype=float)
        self.v = 0.0
        self.w = 0.0
        self.target = (0.0, 0.0)
        self.host_control = False
        self.powered = bool(cfg.start_powered)
        self.last_motion_cmd = -math.inf
        self.phi_right = 0.0  # motor angles, unwrapped (rad)
        self.phi_left = 0.0
        self.speed_right = 0.0  # filtered wheel ground speeds (m/s, chair's sign convention)
        self.speed_left = 0.0
        self.collided = False
        self.stalled_until = -math.inf  # wheels blocked (a kerb, a caught wheel) until then
        self.odometer = 0.0
        self.commands = 0
        self.timeouts = 0
        # monotonic times (the host's clock too: a test measures kill -> zero with them) of the
        # last commanded stop (a moving target set to zero), host release and command timeout
        self.zero_commanded_at: float | None = None
        self.released_at: float | None = None
        self.timeout_at: float | None = None
        self.time = now
        self.speed_mode = 4
        x0, x1, hw = robot.footprint_x_min, robot.footprint_x_max, robot.footprint_half_width
        gx, gy = np.meshgrid(np.linspace(x0, x1, 12), np.linspace(-hw, hw, 6))
        self._body_points = np.stack([gx.ravel(), gy.ravel()], axis=-1)

    # ---- commands
    def apply(self, cmd: P.Command, now: float) -> bytes:
        """Apply a host command; returns the bytes to answer with (possibly empty)."""
        self.commands += 1
        lim = self.cfg.limits
        if cmd.kind == P.CMD_SET_POWER:
            self.powered = cmd.power_on
            if not cmd.power_on:
                self.target = (0.0, 0.0)
                return b""
            return P.power_on_reply()
        if cmd.kind in (P.CMD_SET_VELOCITY, P.CMD_SET_JOYSTICK):
            self.last_motion_cmd = now
            if cmd.user_control != P.USER_CONTROL_HOST or not self.powered:
                if self.host_control:
                    self.released_at = now
                self.host_control = False
                self.target = (0.0, 0.0)  # the rider's joystick is at rest in the simulator
                return b""
            self.host_control = True
            moving = self.target != (0.0, 0.0)
            if cmd.kind == P.CMD_SET_VELOCITY:
                v, w = P.velocity_from_units(cmd.front, cmd.side, self.cfg.tread)
            else:
                v = cmd.front / 100.0 * (lim.v_max_forward if cmd.front >= 0 else lim.v_max_reverse)
                w = -cmd.side / 100.0 * lim.w_max  # positive side turns right
            self.target = (min(max(v, -lim.v_max_reverse), lim.v_max_forward),
                           min(max(w, -lim.w_max), lim.w_max))
            if moving and self.target == (0.0, 0.0):
                self.zero_commanded_at = now
        return b""

    # ---- physics
    def step(self, dt: float, now: float) -> None:
        cfg, lim = self.cfg, self.cfg.limits
        if now - self.last_motion_cmd > cfg.command_timeout_s and self.target != (0.0, 0.0):
            self.target = (0.0, 0.0)
            self.timeouts += 1
            self.timeout_at = now
        tv, tw = self.target if (self.powered and not self.collided) else (0.0, 0.0)
        self.v = _ramp(self.v, tv, lim.accel_v, lim.decel_v, dt)
        self.w = _ramp(self.w, tw, lim.accel_w, lim.decel_w, dt)
        if self.collided or now < self.stalled_until:
            self.v = self.w = 0.0
        x, y, th = self.pose
        if abs(self.w) < 1e-9:
            x += self.v * dt * math.cos(th)
            y += self.v * dt * math.sin(th)
        else:
            x += self.v / self.w * (math.sin(th + self.w * dt) - math.sin(th))
            y -= self.v / self.w * (math.cos(th + self.w * dt) - math.cos(th))
        th = P.wrap_angle(th + self.w * dt)
        self.pose = np.array([x, y, th])
        half = 0.5 * cfg.tread
        er, el = cfg.wheel_radius_error  # the wheels' true radii are off: odometry error
        v_right = (self.v + self.w * half) / (1.0 + er)
        v_left = (self.v - self.w * half) / (1.0 + el)
        # Right motor angle decreases when driving forward (reference.md section 4).
        self.phi_right -= v_right * dt / cfg.wheel_radius
        self.phi_left += v_left * dt / cfg.wheel_radius
        a = 1.0 if cfg.speed_filter_tau_s == 0 else min(1.0, dt / cfg.speed_filter_tau_s)
        self.speed_right += a * (-v_right - self.speed_right)
        self.speed_left += a * (v_left - self.speed_left)
        self.odometer += abs(self.v) * dt
        self.time = now
        if self.v != 0.0 and self._in_collision():
            self.collided = True
            self.v = self.w = 0.0

    def _in_collision(self) -> bool:
        x, y, th = self.pose
        c, s = math.cos(th), math.sin(th)
        bp = self._body_points
        world = np.stack([x + c * bp[:, 0] - s * bp[:, 1], y + s * bp[:, 0] + c * bp[:, 1]], -1)
        rc = self.world.world_to_cell(world)
        ok = self.world.geometry.in_bounds(rc)
        rc = rc[ok]
        return bool(self.occ[rc[:, 0], rc[:, 1]].any())

    def data_set_1(self, now_ms: int) -> P.DataSet1:
        kmh = P.KMH_PER_MPS
        return P.DataSet1(
            battery_level=self.cfg.battery_level,
            right_angle=P.wrap_angle(self.phi_right), left_angle=P.wrap_angle(self.phi_left),
            right_speed_kmh=self.speed_right * kmh, left_speed_kmh=self.speed_left * kmh,
            power_status=1 if self.powered else 0, speed_mode=self.speed_mode,
            error_code=0, timestamp_ms=now_ms % P.TIMESTAMP_WRAP,
        )

    def status(self) -> dict:
        return {"pose": [float(v) for v in self.pose], "v": self.v, "w": self.w,
                "target": list(self.target), "host_control": self.host_control,
                "powered": self.powered, "collided": self.collided, "odometer": self.odometer,
                "commands": self.commands, "command_timeouts": self.timeouts,
                "zero_commanded_at": self.zero_commanded_at, "released_at": self.released_at,
                "timeout_at": self.timeout_at,
                "motor_angles": [self.phi_right, self.phi_left]}


def empty_world(cfg: ChairSimConfig) -> OccupancyGrid:
    n = max(2, int(round(cfg.empty_world_m / cfg.empty_world_resolution)))
    half = 0.5 * n * cfg.empty_world_resolution
    return OccupancyGrid(np.zeros((n, n), np.int8), cfg.empty_world_resolution, (-half, -half, 0.0))


def corrupt_frame(frame: bytes, rng: np.random.Generator) -> bytes:
    """One of: bad checksum, truncated, wrong LEN (fault injection)."""
    kind = int(rng.integers(3))
    if kind == 0:
        return frame[:-1] + bytes([frame[-1] ^ int(rng.integers(1, 256))])
    if kind == 1:
        return frame[: int(rng.integers(2, len(frame)))]
    bad = (frame[1] + int(rng.integers(1, 200))) % 256
    return frame[:1] + bytes([bad]) + frame[2:]


class ChairSimulator:
    """The process: pty, stream timing, scans, stdin fault commands."""

    def __init__(self, cfg: ChairSimConfig, robot: WheelchairParams | None = None,
                 out=sys.stdout) -> None:
        self.cfg = cfg
        self.robot = robot or WheelchairParams()
        self.out = out
        if cfg.map_yaml:
            from jaxwheel.maps.io import load_map

            self.world = load_map(cfg.map_yaml)
        else:
            self.world = empty_world(cfg)
        self.t0 = time.monotonic()
        self.model = ChairModel(cfg, self.world, self.robot, now=self.t0)
        self.rng = np.random.default_rng(cfg.seed)
        self.parser = P.FrameParser(P.HOST_PAYLOAD_LENGTHS)
        self.master = self.slave = -1
        self.slave_path = ""
        self.stream_interval = 0.0
        self.stream_data_set = -1
        self.next_stream = math.inf
        self.reconnect_at = math.inf
        self.freeze_until = -math.inf
        self.scans_on = True
        self.corrupt_probability = cfg.corrupt_probability
        self.frames_sent = 0
        self.frames_dropped = 0
        self.frames_corrupted = 0
        self.running = True
        self.publisher = ScanPublisher(cfg.scan_host, cfg.scan_port)
        self._setup_lidar()

    # ---- lidar
    def _setup_lidar(self) -> None:
        from jaxwheel.maps.lidar import beam_angles, raycast

        lid = self.lidar = self.cfg.lidar.to_lidar_config()
        self._raycast = raycast
        self._angles = beam_angles(lid)
        self._occ_dev = np.asarray(self.model.occ)
        self.helios = self._setup_helios() if lid.model == "helios" else None
        self.scan(time.monotonic())  # compile before the first client can connect
        self.publisher.seq = 0

    def _setup_helios(self):
        """The simulated RS-Helios on the true world (sim.lidar.helios and sim.body defaults);
        the publisher's backlog holds 4 of its frames."""
        import jax

        from jaxwheel.maps.config import HeliosConfig
        from jaxwheel.sim.config import BodyConfig
        from jaxwheel.sim.helios import HeliosScanner
        from jaxwheel.sim.objects3d import body_sections

        cfg = HeliosConfig()
        sections = body_sections(BodyConfig().sections, self.robot)
        scanner = HeliosScanner(cfg, np.asarray(self._angles), self.robot, sections,
                                cfg.person_height)
        scanner.bind(self.world)
        self._helios_key = jax.random.PRNGKey(self.cfg.seed)
        self.publisher.max_backlog = max(self.publisher.max_backlog,
                                         4 * (40 + 12 * len(scanner._dirs)))
        return scanner

    def scan(self, now: float) -> ScanMessage | CloudMessage:
        if self.helios is not None:
            r, frame = self.robot, self.helios.cloud(self._helios_key, self.publisher.seq,
                                                     np.asarray(self.model.pose, float))
            return CloudMessage(seq=self.publisher.seq, stamp=now, rings=frame.rings,
                                mount=(r.lidar_x, r.lidar_y, r.lidar_z, r.lidar_yaw),
                                points=frame.points)
        lid, r = self.lidar, self.robot  # the mount pose is the robot's (robot.lidar_*)
        x, y, th = self.model.pose
        c, s = math.cos(th), math.sin(th)
        sensor = (x + c * r.lidar_x - s * r.lidar_y, y + s * r.lidar_x + c * r.lidar_y,
                  P.wrap_angle(th + r.lidar_yaw))
        ranges = np.asarray(self._raycast(self._occ_dev, self.world.origin, self.world.resolution,
                                          np.asarray(sensor, np.float32), self._angles,
                                          lid.range_min, lid.range_max), dtype=np.float32)
        if lid.noise_std > 0:
            hit = ranges < lid.range_max
            noisy = ranges + self.rng.normal(0.0, lid.noise_std, ranges.shape).astype(np.float32)
            ranges = np.where(hit, np.clip(noisy, lid.range_min, lid.range_max), ranges)
        return ScanMessage(seq=self.publisher.seq, stamp=now,
                           angle_min=float(math.radians(lid.angle_min_deg)),
                           angle_increment=float(lid.angle_increment), range_min=lid.range_min,
                           range_max=lid.range_max, ranges=ranges.astype(np.float32))

    # ---- pty
    def open_pty(self) -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)  # binary link: no echo, no CR/LF translation
        os.set_blocking(self.master, False)
        self.slave_path = os.ttyname(self.slave)
        self.parser.reset()
        if self.cfg.link_path:
            tmp = self.cfg.link_path + ".tmp"
            if os.path.lexists(tmp):
                os.unlink(tmp)
            os.symlink(self.slave_path, tmp)
            os.replace(tmp, self.cfg.link_path)

    def close_pty(self) -> None:
        if self.cfg.link_path and os.path.lexists(self.cfg.link_path):
            os.unlink(self.cfg.link_path)
        for fd in (self.master, self.slave):
            if fd >= 0:
                os.close(fd)
        self.master = self.slave = -1
        self.stream_interval = 0.0
        self.next_stream = math.inf

    def write(self, data: bytes) -> None:
        if self.master < 0 or not data:
            return
        try:
            os.write(self.master, data)
            self.frames_sent += 1
        except BlockingIOError:
            self.frames_dropped += 1  # nobody reads the port: the chair's buffer overflows
        except OSError as exc:
            if exc.errno not in (errno.EIO, errno.EAGAIN):
                raise
            self.frames_dropped += 1

    def emit(self, obj: dict) -> None:
        self.out.write(json.dumps(obj) + "\n")
        self.out.flush()

    def now_ms(self, now: float) -> int:
        return int((now - self.t0) * 1000.0)

    # ---- events
    def handle_bytes(self, data: bytes, now: float) -> None:
        for payload in self.parser.feed(data, now):
            try:
                cmd = P.decode_command(payload)
            except P.ProtocolError:
                continue
            if cmd.kind == P.CMD_START:
                self.stream_data_set = cmd.data_set
                self.stream_interval = max(cmd.interval_ms, 10) / 1000.0
                self.model.speed_mode = cmd.speed_mode
                self.next_stream = now
            elif cmd.kind == P.CMD_STOP:
                self.stream_interval = 0.0
                self.next_stream = math.inf
            else:
                self.write(self.model.apply(cmd, now))

    def send_stream(self, now: float) -> None:
        if now < self.freeze_until:
            return
        if self.stream_data_set == P.DATA_SET_1:
            frame = P.encode_data_set_1(self.model.data_set_1(self.now_ms(now)))
        elif self.stream_data_set == P.DATA_SET_0:
            lim = self.cfg.limits
            prof = [min(60, int(lim.v_max_forward * 36)), 30, 80, min(30, int(lim.v_max_reverse * 36)),
                    30, 60, min(35, int(lim.w_max * self.cfg.tread * 18)), 30, 80]
            frame = P.encode_frame(bytes([P.DATA_SET_0, self.model.speed_mode] + prof))
        else:
            return
        if self.corrupt_probability > 0 and self.rng.random() < self.corrupt_probability:
            frame = corrupt_frame(frame, self.rng)
            self.frames_corrupted += 1
        self.write(frame)

    def garbage_burst(self) -> None:
        frame = P.encode_data_set_1(self.model.data_set_1(self.now_ms(time.monotonic())))
        bad = [frame[:-1] + bytes([frame[-1] ^ 0x5A]), frame[:17], frame[:1] + b"\x05" + frame[2:],
               bytes(self.rng.integers(0, 256, 23, dtype=np.uint8))]
        for b in bad:
            self.write(b)
        self.frames_corrupted += len(bad)

    def stdin_command(self, line: str, now: float) -> None:
        parts = line.split()
        if not parts:
            return
        op, args = parts[0], parts[1:]
        try:
            if op == "status":
                pass
            elif op == "disconnect":
                self.close_pty()
                self.reconnect_at = now + float(args[0])
            elif op == "stall":
                self.model.stalled_until = now + float(args[0])
            elif op == "freeze":
                self.freeze_until = now + float(args[0])
            elif op == "scans":
                self.scans_on = args[0] == "on"
            elif op == "corrupt":
                self.corrupt_probability = float(args[0])
            elif op == "garbage":
                self.garbage_burst()
            elif op == "quit":
                self.running = False
            else:
                self.emit({"error": f"unknown command {op!r}"})
                return
        except (IndexError, ValueError):
            self.emit({"error": f"bad arguments in {line.strip()!r}"})
            return
        self.emit(self.status(now, op))

    def status(self, now: float, event: str = "status") -> dict:
        return {"event": event, "t": now - self.t0, "monotonic_s": now, "pty": self.slave_path,
                "connected": self.master >= 0, **self.model.status(),
                "parser": self.parser.stats.as_dict(), "frames_sent": self.frames_sent,
                "frames_dropped": self.frames_dropped, "frames_corrupted": self.frames_corrupted,
                "scans_sent": self.publisher.seq, "scan_clients": len(self.publisher.clients)}

    # ---- main loop
    def run(self) -> None:
        cfg = self.cfg
        if cfg.realtime_priority > 0:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(cfg.realtime_priority))
            except (OSError, AttributeError) as exc:
                print(f"chair-sim: realtime priority not granted ({exc})", file=sys.stderr)
        self.open_pty()
        self.out.write(self.slave_path + "\n")
        self.emit({"event": "ready", "pty": self.slave_path, "link": cfg.link_path,
                   "scan_port": self.publisher.port})
        dt = 1.0 / cfg.physics_rate_hz
        sim_time = time.monotonic()
        next_scan = sim_time
        next_status = sim_time + cfg.status_interval_s if cfg.status_interval_s > 0 else math.inf
        stdin_fd = sys.stdin.fileno() if not sys.stdin.closed else -1
        stdin_buf = b""
        while self.running:
            now = time.monotonic()
            while sim_time + dt <= now:
                sim_time += dt
                self.model.step(dt, sim_time)
            if now >= self.reconnect_at:
                self.reconnect_at = math.inf
                self.open_pty()
                self.emit({"event": "reconnected", "pty": self.slave_path})
            if now >= self.next_stream:
                self.send_stream(now)
                self.next_stream += self.stream_interval
                if self.next_stream < now:  # fell behind (loaded machine): skip, keep the phase
                    self.next_stream = now + self.stream_interval
            if now >= next_scan:
                next_scan += 1.0 / cfg.scan_rate_hz
                if next_scan < now:
                    next_scan = now + 1.0 / cfg.scan_rate_hz
                self.publisher.accept()
                if self.scans_on and self.publisher.clients:
                    self.publisher.publish(self.scan(now))
            if now >= next_status:
                next_status += cfg.status_interval_s
                self.emit(self.status(now))
            wake = min(sim_time + dt, self.next_stream, next_scan, self.reconnect_at, next_status)
            fds = [fd for fd in (self.master, stdin_fd, self.publisher.fileno()) if fd >= 0]
            try:
                ready, _, _ = select.select(fds, [], [], max(0.0, wake - time.monotonic()))
            except InterruptedError:
                continue
            now = time.monotonic()
            if self.master >= 0 and self.master in ready:
                try:
                    data = os.read(self.master, 4096)
                except BlockingIOError:
                    data = b""
                except OSError as exc:
                    if exc.errno != errno.EIO:  # EIO: no process has the slave open
                        raise
                    data = b""
                if data:
                    self.handle_bytes(data, now)
            if stdin_fd >= 0 and stdin_fd in ready:
                chunk = os.read(stdin_fd, 4096)
                if not chunk:
                    stdin_fd = -1  # stdin closed: keep running until a signal
                stdin_buf += chunk
                while b"\n" in stdin_buf:
                    line, stdin_buf = stdin_buf.split(b"\n", 1)
                    self.stdin_command(line.decode(errors="replace"), now)
            if self.publisher.fileno() in ready:
                self.publisher.accept()
        self.close()

    def close(self) -> None:
        self.close_pty()
        self.publisher.close()


def build_parser(prog: str, description: str, default_yaml: str) -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=prog, description=description)
    ap.add_argument("--config", default=default_yaml, help="YAML config (default: %(default)s)")
    ap.add_argument("overrides", nargs="*", help="key=value config overrides")
    return ap


def main(argv: list[str] | None = None) -> int:
    ap = build_parser("jaxwheel-chair-sim", "Simulated WHILL Model CR on a pseudo-terminal.",
                      default_config_path("chair_sim"))
    args = ap.parse_args(argv)
    try:
        cfg = load_config(ChairSimConfig, args.config, args.overrides)
        sim = ChairSimulator(cfg)
    except JaxwheelError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2

    def stop(signum, frame):
        sim.running = False

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    try:
        sim.run()
    finally:
        sim.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
