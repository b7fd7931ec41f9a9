"""ROS 2 bags without ROS: rosbag2 directories with MCAP storage, written with ``rosbags``.

:class:`BagWriter` streams messages as they happen (the simulator writes a finished episode, the
hardware bridge writes live from its control and planning threads; writes are serialised by a
lock). Topics and types (REP-105 frames map -> odom -> base_link -> laser):

========================  ===========================  =========================================
topic                     type                         written by
========================  ===========================  =========================================
``/odom``                 nav_msgs/msg/Odometry        :meth:`BagWriter.write_odom` (frame odom,
                                                       child base_link; also /tf odom->base_link)
``/scan``                 sensor_msgs/msg/LaserScan    :meth:`BagWriter.write_scan` (frame laser)
``/cmd_vel``              geometry_msgs/msg/Twist      :meth:`BagWriter.write_cmd_vel`
``/plan``, ``/local_plan`` nav_msgs/msg/Path           :meth:`BagWriter.write_path` (frame map)
``/map``                  nav_msgs/msg/OccupancyGrid   :meth:`BagWriter.write_map`
``/tf``, ``/tf_static``   tf2_msgs/msg/TFMessage       write_odom, :meth:`BagWriter.write_static_tf`
``/rosout``               rcl_interfaces/msg/Log       :meth:`BagWriter.write_log` (the bridge's
                                                       events: goals, controller status, stops)
========================  ===========================  =========================================

Times: each ``t`` is seconds; the message stamp and bag timestamp are ``time_offset_ns +
round(t * 1e9)`` (a simulator passes sim time with offset 0; the bridge passes monotonic seconds
and the wall-clock offset, or ``time.time()`` with offset 0). Foxglove and ``ros2 bag`` open the
result (bag metadata version 8, CDR messages from the ROS 2 Humble type store).
"""

from __future__ import annotations

import math
import os
import shutil
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from jaxwheel.errors import JaxwheelError
from jaxwheel.maps.grid import OccupancyGrid

ODOM_TYPE = "nav_msgs/msg/Odometry"
SCAN_TYPE = "sensor_msgs/msg/LaserScan"
TWIST_TYPE = "geometry_msgs/msg/Twist"
PATH_TYPE = "nav_msgs/msg/Path"
MAP_TYPE = "nav_msgs/msg/OccupancyGrid"
TF_TYPE = "tf2_msgs/msg/TFMessage"
LOG_TYPE = "rcl_interfaces/msg/Log"


class BagError(JaxwheelError):
    """A bag cannot be written (path exists, writer closed, bad message values)."""


def yaw_to_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation about z."""
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


def quaternion_to_yaw(x: float, y: float, z: float, w: float) -> float:
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class BagWriter:
    """A streaming rosbag2 (MCAP) writer; use as a context manager or call open()/close().

    ``path`` is the bag directory to create; an existing one is refused unless ``overwrite``
    (an episode's bag re-written by the simulator; the hardware bridge never passes it).
    ``split_s`` > 0: written as complete MCAP files of ``split_s`` seconds with the metadata
    updated after each and the split in progress flushed every ``flush_s``
    (:class:`jaxwheel.io.rosbag_split.SplitBagStorage`: a killed writer leaves a readable bag);
    0: one file, readable once closed.
    """

    def __init__(self, path: str | os.PathLike, *, time_offset_ns: int = 0,
                 overwrite: bool = False, odom_frame: str = "odom", base_frame: str = "base_link",
                 laser_frame: str = "laser", map_frame: str = "map",
                 store: Stores = Stores.ROS2_HUMBLE, version: int = 8, split_s: float = 0.0,
                 flush_s: float = 1.0):
        self.path = Path(path)
        self.time_offset_ns = int(time_offset_ns)
        self.overwrite = bool(overwrite)
        if split_s > 0 and overwrite:
            raise BagError(f"{path}: a split bag is never written over an existing one")
        self.split_s, self.flush_s = float(split_s), float(flush_s)
        self.odom_frame, self.base_frame = odom_frame, base_frame
        self.laser_frame, self.map_frame = laser_frame, map_frame
        self.typestore = get_typestore(store)
        self.version = version
        self._writer: Writer | None = None
        self._connections: dict[str, Any] = {}
        self._lock = threading.Lock()
        self.counts: dict[str, int] = {}
        t = self.typestore.types
        self._Time, self._Header = t["builtin_interfaces/msg/Time"], t["std_msgs/msg/Header"]
        self._Point, self._Quat = t["geometry_msgs/msg/Point"], t["geometry_msgs/msg/Quaternion"]
        self._Pose, self._Vec3 = t["geometry_msgs/msg/Pose"], t["geometry_msgs/msg/Vector3"]
        self._Twist = t[TWIST_TYPE]

    # -- lifecycle ------------------------------------------------------------------------

    def open(self) -> BagWriter:
        if self._writer is not None:
            return self
        if self.path.exists():
            if not self.overwrite:
                raise BagError(f"{self.path}: bag directory exists (pass overwrite=True)")
            shutil.rmtree(self.path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if self.split_s > 0:
            from jaxwheel.io.rosbag_split import SplitBagStorage

            try:
                self._writer = SplitBagStorage(self.path, split_s=self.split_s,
                                               flush_s=self.flush_s, version=self.version)
            except FileExistsError:
                raise BagError(f"{self.path}: bag directory exists") from None
            return self
        writer = Writer(self.path, version=self.version, storage_plugin=StoragePlugin.MCAP)
        writer.open()
        self._writer = writer
        return self

    def close(self) -> None:
        with self._lock:
            if self._writer is not None:
                self._writer.close()
                self._writer = None

    def tick(self) -> None:
        """A split bag's periodic work (finish a split, flush its chunk) when no message comes."""
        with self._lock:
            if self._writer is not None and self.split_s > 0:
                self._writer.tick()

    @property
    def is_open(self) -> bool:
        return self._writer is not None

    def __enter__(self) -> BagWriter:
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    # -- helpers ----------------------------------------------------------------------------

    def stamp_ns(self, t: float) -> int:
        if not math.isfinite(float(t)):
            raise BagError(f"{self.path}: message time must be finite, got {t}")
        return self.time_offset_ns + int(round(float(t) * 1e9))

    def _header(self, ns: int, frame_id: str):
        return self._Header(stamp=self._Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000),
                            frame_id=frame_id)

    def _pose(self, x: float, y: float, yaw: float):
        qx, qy, qz, qw = yaw_to_quaternion(float(yaw))
        return self._Pose(position=self._Point(x=float(x), y=float(y), z=0.0),
                          orientation=self._Quat(x=qx, y=qy, z=qz, w=qw))

    def _write(self, topic: str, msgtype: str, ns: int, msg: Any) -> None:
        data = self.typestore.serialize_cdr(msg, msgtype)
        with self._lock:
            if self._writer is None:
                raise BagError(f"{self.path}: bag is not open")
            if self.split_s > 0:
                known = self._connections.setdefault(topic, msgtype)
                if known != msgtype:
                    raise BagError(f"{topic}: already has type {known}, not {msgtype}")
                self._writer.write(topic, msgtype, ns, data, self.typestore)
                self.counts[topic] = self.counts.get(topic, 0) + 1
                return
            conn = self._connections.get(topic)
            if conn is None:
                conn = self._writer.add_connection(topic, msgtype, typestore=self.typestore)
                self._connections[topic] = conn
            elif conn.msgtype != msgtype:
                raise BagError(f"{topic}: already has type {conn.msgtype}, not {msgtype}")
            self._writer.write(conn, ns, data)
            self.counts[topic] = self.counts.get(topic, 0) + 1

    def _transform(self, ns: int, parent: str, child: str, pose):
        t = self.typestore.types
        x, y, yaw = (float(v) for v in pose)
        qx, qy, qz, qw = yaw_to_quaternion(yaw)
        return t["geometry_msgs/msg/TransformStamped"](
            header=self._header(ns, parent), child_frame_id=child,
            transform=t["geometry_msgs/msg/Transform"](
                translation=self._Vec3(x=x, y=y, z=0.0),
                rotation=self._Quat(x=qx, y=qy, z=qz, w=qw)))

    # -- messages ---------------------------------------------------------------------------

    def write_odom(self, t: float, pose, vel, topic: str = "/odom", tf: bool = True) -> None:
        """Odometry: pose (x, y, theta) in the odom frame, vel (v, w) in base_link."""
        x, y, yaw = (float(v) for v in pose)
        v, w = (float(u) for u in vel)
        ns = self.stamp_ns(t)
        types = self.typestore.types
        msg = types[ODOM_TYPE](
            header=self._header(ns, self.odom_frame), child_frame_id=self.base_frame,
            pose=types["geometry_msgs/msg/PoseWithCovariance"](
                pose=self._pose(x, y, yaw), covariance=np.zeros(36)),
            twist=types["geometry_msgs/msg/TwistWithCovariance"](
                twist=self._Twist(linear=self._Vec3(x=v, y=0.0, z=0.0),
                                  angular=self._Vec3(x=0.0, y=0.0, z=w)),
                covariance=np.zeros(36)))
        self._write(topic, ODOM_TYPE, ns, msg)
        if tf:
            tf_msg = types[TF_TYPE](transforms=[
                self._transform(ns, self.odom_frame, self.base_frame, (x, y, yaw))])
            self._write("/tf", TF_TYPE, ns, tf_msg)

    def write_log(self, t: float, message: str, name: str, warning: bool = False,
                  topic: str = "/rosout") -> None:
        """One log line (level INFO, or WARN) from node ``name``, as ROS nodes log to /rosout."""
        ns = self.stamp_ns(t)
        log_type = self.typestore.types[LOG_TYPE]
        msg = log_type(stamp=self._header(ns, "").stamp,
                       level=log_type.WARN if warning else log_type.INFO, name=name,
                       msg=str(message), file="", function="", line=0)
        self._write(topic, LOG_TYPE, ns, msg)

    def write_static_tf(self, t: float, parent: str, child: str, pose) -> None:
        """A fixed transform (x, y, yaw) parent -> child on /tf_static."""
        ns = self.stamp_ns(t)
        msg = self.typestore.types[TF_TYPE](transforms=[self._transform(ns, parent, child, pose)])
        self._write("/tf_static", TF_TYPE, ns, msg)

    def write_scan(self, t: float, angle_min: float, angle_increment: float, ranges,
                   range_min: float, range_max: float, topic: str = "/scan",
                   frame_id: str | None = None, scan_time: float = 0.1) -> None:
        """A LaserScan; ranges (B,) metres, beam j at angle_min + j * angle_increment."""
        ranges = np.asarray(ranges, dtype=np.float32).reshape(-1)
        ns = self.stamp_ns(t)
        n = ranges.shape[0]
        msg = self.typestore.types[SCAN_TYPE](
            header=self._header(ns, frame_id or self.laser_frame),
            angle_min=float(angle_min),
            angle_max=float(angle_min + angle_increment * max(n - 1, 0)),
            angle_increment=float(angle_increment),
            time_increment=float(scan_time / n) if n else 0.0, scan_time=float(scan_time),
            range_min=float(range_min), range_max=float(range_max),
            ranges=ranges, intensities=np.zeros(0, np.float32))
        self._write(topic, SCAN_TYPE, ns, msg)

    def write_cmd_vel(self, t: float, v: float, w: float, topic: str = "/cmd_vel") -> None:
        ns = self.stamp_ns(t)
        msg = self._Twist(linear=self._Vec3(x=float(v), y=0.0, z=0.0),
                          angular=self._Vec3(x=0.0, y=0.0, z=float(w)))
        self._write(topic, TWIST_TYPE, ns, msg)

    def write_path(self, topic: str, t: float, poses, frame_id: str | None = None) -> None:
        """A Path of poses (M, 3) (x, y, theta; theta may be absent: (M, 2) -> 0)."""
        poses = np.asarray(poses, dtype=float)
        poses = np.zeros((0, 3)) if poses.size == 0 else np.atleast_2d(poses)
        if poses.ndim != 2 or poses.shape[1] not in (2, 3):
            raise BagError(f"{topic}: path poses must be (M, 3) or (M, 2), got {poses.shape}")
        if poses.shape[1] == 2:
            poses = np.concatenate([poses, np.zeros((len(poses), 1))], axis=1)
        ns = self.stamp_ns(t)
        frame = frame_id or self.map_frame
        types = self.typestore.types
        stamped = [types["geometry_msgs/msg/PoseStamped"](header=self._header(ns, frame),
                                                           pose=self._pose(*p[:3]))
                   for p in poses]
        msg = types[PATH_TYPE](header=self._header(ns, frame), poses=stamped)
        self._write(topic, PATH_TYPE, ns, msg)

    def write_map(self, t: float, grid: OccupancyGrid, topic: str = "/map") -> None:
        """An OccupancyGrid in the map frame (row-major, row 0 = smallest y, as ROS)."""
        ns = self.stamp_ns(t)
        types = self.typestore.types
        rows, cols = grid.shape
        info = types["nav_msgs/msg/MapMetaData"](
            map_load_time=self._header(ns, "").stamp, resolution=float(grid.resolution),
            width=int(cols), height=int(rows), origin=self._pose(*grid.origin))
        msg = types[MAP_TYPE](header=self._header(ns, self.map_frame), info=info,
                              data=np.ascontiguousarray(grid.data, np.int8).reshape(-1))
        self._write(topic, MAP_TYPE, ns, msg)


def write_episode_bag(
    path: str | os.PathLike,
    t: np.ndarray,
    poses: np.ndarray | None = None,
    velocities: np.ndarray | None = None,
    commands: np.ndarray | None = None,
    *,
    plans: Sequence[tuple[float, np.ndarray]] = (),
    local_plans: Sequence[np.ndarray | None] = (),
    scans: dict[str, Any] | None = None,
    grid: OccupancyGrid | None = None,
    laser_mount: Sequence[float] = (0.0, 0.0, 0.0),
    overwrite: bool = True,
    time_offset_ns: int = 0,
) -> dict[str, int]:
    """Write one episode from plain arrays; returns the message count per topic.

    t (T,), poses (T, 3) for /odom, velocities (T, 2) measured (v, w), commands (T, 2) for
    /cmd_vel; ``plans``: (t, poses (M, 3)) global paths for /plan; ``local_plans``: per step an
    (N+1, 3) prediction or None for /local_plan; ``scans``: dict with t (S,), ranges (S, B),
    angle_min, angle_increment, range_min, range_max; ``grid`` is written once on /map;
    ``laser_mount`` (x, y, yaw) of the laser in base_link goes to /tf_static. Passing an
    ``EpisodeRecord`` as ``t`` (and no arrays) writes :func:`write_record_bag`.
    """
    if hasattr(t, "pose_true") and poses is None:
        return write_record_bag(path, t, overwrite=overwrite)
    t = np.asarray(t, float).reshape(-1)
    poses = np.asarray(poses, float).reshape(-1, 3)
    velocities = np.asarray(velocities, float).reshape(-1, 2)
    commands = np.asarray(commands, float).reshape(-1, 2)
    n = t.shape[0]
    for name, arr in (("poses", poses), ("velocities", velocities), ("commands", commands)):
        if arr.shape[0] != n:
            raise BagError(f"{path}: {name} has {arr.shape[0]} rows, t has {n}")
    if local_plans and len(local_plans) != n:
        raise BagError(f"{path}: local_plans has {len(local_plans)} entries, t has {n}")
    events: list[tuple[float, int, Any]] = []  # (time, order, writer call) merged by time
    with BagWriter(path, overwrite=overwrite, time_offset_ns=time_offset_ns) as bag:
        t0 = float(t[0]) if n else 0.0
        bag.write_static_tf(t0, bag.map_frame, bag.odom_frame, (0.0, 0.0, 0.0))
        bag.write_static_tf(t0, bag.base_frame, bag.laser_frame, laser_mount)
        if grid is not None:
            bag.write_map(t0, grid)
        for k in range(n):
            events.append((t[k], 0, lambda k=k: bag.write_odom(t[k], poses[k], velocities[k])))
            events.append((t[k], 3, lambda k=k: bag.write_cmd_vel(t[k], *commands[k])))
            if local_plans and local_plans[k] is not None:
                events.append((t[k], 4, lambda k=k: bag.write_path("/local_plan", t[k],
                                                                   local_plans[k])))
        for tp, path_poses in plans:
            events.append((float(tp), 2, lambda tp=tp, pp=path_poses: bag.write_path(
                "/plan", tp, pp)))
        if scans is not None:
            st = np.asarray(scans["t"], float).reshape(-1)
            sr = np.asarray(scans["ranges"], np.float32)
            for k in range(st.shape[0]):
                events.append((st[k], 1, lambda k=k: bag.write_scan(
                    st[k], scans["angle_min"], scans["angle_increment"], sr[k],
                    scans["range_min"], scans["range_max"])))
        events.sort(key=lambda e: (e[0], e[1]))
        for _, _, call in events:
            call()
        return dict(bag.counts)


def write_record_bag(path: str | os.PathLike, record, laser_mount: Sequence[float] | None = None,
                     overwrite: bool = True) -> dict[str, int]:
    """Adapter: write a ``jaxwheel.sim.record.EpisodeRecord`` (odometry = the pose estimate)."""
    scans = None
    if record.scans is not None:
        s = record.scans
        scans = {"t": s.t, "ranges": s.ranges, "angle_min": s.angle_min,
                 "angle_increment": s.angle_increment, "range_min": s.range_min,
                 "range_max": s.range_max}
        if laser_mount is None and len(s.t):
            # The mount in base_link from the first scan's sensor pose and the true pose.
            k = int(np.argmin(np.abs(record.t - s.t[0])))
            px, py, pth = record.pose_true[k]
            dx, dy = s.mount_pose[0, 0] - px, s.mount_pose[0, 1] - py
            c, sn = math.cos(pth), math.sin(pth)
            laser_mount = (c * dx + sn * dy, -sn * dx + c * dy,
                           math.remainder(s.mount_pose[0, 2] - pth, 2 * math.pi))
    return write_episode_bag(
        path, record.t, record.pose_est, record.velocity_measured, record.command,
        plans=[(p.t, p.poses) for p in record.plans],
        local_plans=list(record.prediction) if record.prediction else (),
        scans=scans, grid=record.true_map, laser_mount=laser_mount or (0.0, 0.0, 0.0),
        overwrite=overwrite)
