"""Laser scans over a loopback TCP socket: a publisher (the LiDAR side) and a subscriber.

Wire format (version 1), all little-endian, one message after another on the stream::

    offset size type     field
    0      4    char[4]  magic  b"JWSC"
    4      2    u16      version (1)
    6      2    u16      n_beams
    8      4    u32      seq (0, 1, 2, ... per publisher)
    12     8    f64      stamp: sender's CLOCK_MONOTONIC seconds (same clock as the receiver's
                         time.monotonic() on one machine)
    20     4    f32      angle_min (rad, sensor frame, REP-103: counter-clockwise from x)
    24     4    f32      angle_increment (rad)
    28     4    f32      range_min (m)
    32     4    f32      range_max (m): a beam with no return reports exactly range_max
    36     4*n  f32[n]   ranges (m)

A message is 36 + 4 * n_beams bytes.

A 3-D LiDAR's point cloud (issue 20) is the second message kind on the same stream::

    offset size type       field
    0      4    char[4]    magic  b"JWPC"
    4      2    u16        version (1)
    6      2    u16        rings
    8      4    u32        n_points
    12     4    u32        seq
    16     8    f64        stamp (as above)
    24     16   f32[4]     the LiDAR's mount in base_link: x, y, z (m), yaw (rad)
    40     12*n f32[n, 3]  points (m, LiDAR frame, x forward, z up); NaN rows: no return

The publisher binds loopback only and sends each scan to
every connected client; a client that cannot keep up (more than ``max_backlog`` bytes queued)
is dropped, so a stalled subscriber never stalls the LiDAR side.
"""

from __future__ import annotations

import socket
import struct
import threading
import time
from typing import NamedTuple

import numpy as np

from jaxwheel.errors import JaxwheelError

MAGIC = b"JWSC"
VERSION = 1
HEADER = struct.Struct("<4sHHIdffff")
CLOUD_MAGIC = b"JWPC"
CLOUD_HEADER = struct.Struct("<4sHHIIdffff")
LOOPBACK = ("127.0.0.1", "localhost", "::1")


class ScanFormatError(JaxwheelError):
    """A byte stream that is not a scan message of this format."""


class ScanMessage(NamedTuple):
    seq: int
    stamp: float
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    ranges: np.ndarray  # (n,) float32

    @property
    def angles(self) -> np.ndarray:
        return (self.angle_min + self.angle_increment * np.arange(len(self.ranges))).astype(
            np.float32)


class CloudMessage(NamedTuple):
    """One 3-D LiDAR frame (jaxwheel.sim.helios.CloudFrame on the wire)."""

    seq: int
    stamp: float
    rings: int
    mount: tuple[float, float, float, float]  # x, y, z, yaw of the LiDAR in base_link
    points: np.ndarray  # (n, 3) float32, LiDAR frame; NaN rows: no return

    def lidar_to_base(self) -> np.ndarray:
        """(4, 4) homogeneous transform LiDAR -> base_link."""
        x, y, z, yaw = self.mount
        c, s = np.cos(yaw), np.sin(yaw)
        return np.array([[c, -s, 0, x], [s, c, 0, y], [0, 0, 1, z], [0, 0, 0, 1]], float)


def encode_cloud(msg: CloudMessage) -> bytes:
    points = np.ascontiguousarray(msg.points, dtype="<f4").reshape(-1, 3)
    head = CLOUD_HEADER.pack(CLOUD_MAGIC, VERSION, msg.rings, len(points), msg.seq & 0xFFFFFFFF,
                             float(msg.stamp), *(float(v) for v in msg.mount))
    return head + points.tobytes()


def decode_message(buf: bytes) -> tuple[ScanMessage | CloudMessage | None, int]:
    """A scan or a cloud from the front of ``buf`` -> (message or None if incomplete, bytes
    used); ScanFormatError for anything else."""
    if len(buf) >= 4 and bytes(buf[:4]) == CLOUD_MAGIC:
        if len(buf) < CLOUD_HEADER.size:
            return None, 0
        _, version, rings, n, seq, stamp, mx, my, mz, myaw = CLOUD_HEADER.unpack_from(buf)
        if version != VERSION:
            raise ScanFormatError(f"cloud stream: bad version {version}")
        size = CLOUD_HEADER.size + 12 * n
        if len(buf) < size:
            return None, 0
        points = np.frombuffer(buf, dtype="<f4", count=3 * n, offset=CLOUD_HEADER.size)
        return CloudMessage(seq, stamp, rings, (mx, my, mz, myaw),
                            points.reshape(n, 3).astype(np.float32)), size
    return decode_scan(buf)


def encode_scan(msg: ScanMessage) -> bytes:
    ranges = np.ascontiguousarray(msg.ranges, dtype="<f4")
    head = HEADER.pack(MAGIC, VERSION, len(ranges), msg.seq & 0xFFFFFFFF, float(msg.stamp),
                       msg.angle_min, msg.angle_increment, msg.range_min, msg.range_max)
    return head + ranges.tobytes()


def decode_scan(buf: bytes) -> tuple[ScanMessage | None, int]:
    """Decode one message from the front of ``buf`` -> (message or None if incomplete, bytes used)."""
    if len(buf) < HEADER.size:
        return None, 0
    magic, version, n, seq, stamp, amin, ainc, rmin, rmax = HEADER.unpack_from(buf)
    if magic != MAGIC or version != VERSION:
        raise ScanFormatError(f"scan stream: bad magic/version {magic!r}/{version}")
    size = HEADER.size + 4 * n
    if len(buf) < size:
        return None, 0
    ranges = np.frombuffer(buf, dtype="<f4", count=n, offset=HEADER.size).astype(np.float32)
    return ScanMessage(seq, stamp, amin, ainc, rmin, rmax, ranges), size


class ScanPublisher:
    """TCP server on a loopback address; :meth:`publish` sends to all clients without blocking."""

    def __init__(self, host: str = "127.0.0.1", port: int = 0, max_backlog: int = 1 << 16) -> None:
        if host not in LOOPBACK:
            raise ScanFormatError(f"scan publisher: host must be loopback, got {host!r}")
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind(("127.0.0.1" if host == "localhost" else host, port))
        self.sock.listen(4)
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]
        self.clients: list[tuple[socket.socket, bytearray]] = []
        self.max_backlog = max_backlog
        self.seq = 0

    def fileno(self) -> int:
        return self.sock.fileno() if self.sock is not None else -1

    def accept(self) -> None:
        while True:
            try:
                conn, _ = self.sock.accept()
            except (BlockingIOError, OSError):
                return
            conn.setblocking(False)
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self.clients.append((conn, bytearray()))

    def publish(self, msg: ScanMessage | CloudMessage) -> None:
        encode = encode_cloud if isinstance(msg, CloudMessage) else encode_scan
        data = encode(msg._replace(seq=self.seq))
        self.seq += 1
        alive = []
        for conn, backlog in self.clients:
            backlog += data
            try:
                sent = conn.send(backlog)
                del backlog[:sent]
            except BlockingIOError:
                pass
            except OSError:
                conn.close()
                continue
            if len(backlog) > self.max_backlog:
                conn.close()
                continue
            alive.append((conn, backlog))
        self.clients = alive

    def close(self) -> None:
        for conn, _ in self.clients:
            conn.close()
        self.clients = []
        if self.sock is not None:
            self.sock.close()
            self.sock = None


class ScanSubscriber:
    """A background thread that keeps a connection to a publisher (reconnecting) and hands every
    scan to ``on_scan(msg, received_monotonic)``."""

    def __init__(self, host: str, port: int, on_scan, reconnect_s: float = 0.5,
                 thread_init=None) -> None:
        if host not in LOOPBACK:
            raise ScanFormatError(f"scan subscriber: host must be loopback, got {host!r}")
        self.addr = ("127.0.0.1" if host == "localhost" else host, int(port))
        self.on_scan = on_scan
        self.reconnect_s = reconnect_s
        self.thread_init = thread_init  # called first on the subscriber thread (e.g. priority)
        self.received = 0
        self.format_errors = 0
        self.connected = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="scan-subscriber", daemon=True)

    def start(self) -> ScanSubscriber:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread.ident is not None:  # (a start-up that failed before start())
            self._thread.join(timeout=2.0)

    def _run(self) -> None:
        if self.thread_init is not None:
            self.thread_init()
        while not self._stop.is_set():
            try:
                sock = socket.create_connection(self.addr, timeout=self.reconnect_s)
            except OSError:
                self._stop.wait(self.reconnect_s)
                continue
            self.connected = True
            sock.settimeout(0.2)
            buf = bytearray()
            try:
                while not self._stop.is_set():
                    try:
                        chunk = sock.recv(65536)
                    except TimeoutError:
                        continue
                    if not chunk:
                        break
                    buf += chunk
                    while True:
                        msg, used = decode_message(buf)
                        if msg is None:
                            break
                        del buf[:used]
                        self.received += 1
                        self.on_scan(msg, time.monotonic())
            except ScanFormatError:
                self.format_errors += 1
            except OSError:
                pass
            finally:
                self.connected = False
                sock.close()
            self._stop.wait(self.reconnect_s)
