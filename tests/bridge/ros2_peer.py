"""A ROS 2 system as the bridge meets it, in one process that imports only cyclonedds and the
standard library (no jaxwheel): the ROS 2 types defined here by their DDS type names, the way a
ROS 2 node on rmw_cyclonedds_cpp puts them on the wire.

It relays the chair simulator's LiDAR (its scan socket, format version 1 of docs/bridge.md
section 6, read with struct) as ``sensor_msgs/LaserScan`` on ``/scan`` (or as a PointCloud2
on ``/points``: ``--points``), and subscribes to everything the bridge publishes. Commands on
stdin, one per line, each answered by one JSON line on stdout:

    goal X Y YAW [FRAME]   a PoseStamped on /goal_pose (frame "map" unless given)
    flood N X Y YAW        N random goals at 1 kHz, then this one
    bad_goal nan|zero_q|frame
    bad_scan               a LaserScan whose range count does not match its angles
    bad_cloud no_z|row_step
    sensor scan|points     relay the LiDAR as LaserScan on /scan or PointCloud2 on /points
    summary                what was received so far
    quit

Usage: python ros2_peer.py DOMAIN_ID SCAN_PORT [--points]
"""

# No `from __future__ import annotations`: cyclonedds reads the annotations at runtime.
import json
import math
import random
import socket
import struct
import sys
import threading
import time
from dataclasses import dataclass, field

from cyclonedds.domain import Domain, DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float32, float64, int8, int32, sequence, uint8, uint32
from cyclonedds.internal import InvalidSample
from cyclonedds.pub import DataWriter
from cyclonedds.qos import Policy, Qos
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32 = 0
    nanosec: uint32 = 0


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0


@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


@dataclass
class PoseStamped(IdlStruct, typename="geometry_msgs::msg::dds_::PoseStamped_"):
    header: Header = field(default_factory=Header)
    pose: Pose = field(default_factory=Pose)


@dataclass
class PoseArray(IdlStruct, typename="geometry_msgs::msg::dds_::PoseArray_"):
    header: Header = field(default_factory=Header)
    poses: sequence[Pose] = field(default_factory=list)


@dataclass
class Transform(IdlStruct, typename="geometry_msgs::msg::dds_::Transform_"):
    translation: Vector3 = field(default_factory=Vector3)
    rotation: Quaternion = field(default_factory=Quaternion)


@dataclass
class TransformStamped(IdlStruct, typename="geometry_msgs::msg::dds_::TransformStamped_"):
    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    transform: Transform = field(default_factory=Transform)


@dataclass
class TFMessage(IdlStruct, typename="tf2_msgs::msg::dds_::TFMessage_"):
    transforms: sequence[TransformStamped] = field(default_factory=list)


@dataclass
class LaserScan(IdlStruct, typename="sensor_msgs::msg::dds_::LaserScan_"):
    header: Header = field(default_factory=Header)
    angle_min: float32 = 0.0
    angle_max: float32 = 0.0
    angle_increment: float32 = 0.0
    time_increment: float32 = 0.0
    scan_time: float32 = 0.0
    range_min: float32 = 0.0
    range_max: float32 = 0.0
    ranges: sequence[float32] = field(default_factory=list)
    intensities: sequence[float32] = field(default_factory=list)


@dataclass
class PointField(IdlStruct, typename="sensor_msgs::msg::dds_::PointField_"):
    name: str = ""
    offset: uint32 = 0
    datatype: uint8 = 0
    count: uint32 = 0


@dataclass
class PointCloud2(IdlStruct, typename="sensor_msgs::msg::dds_::PointCloud2_"):
    header: Header = field(default_factory=Header)
    height: uint32 = 0
    width: uint32 = 0
    fields: sequence[PointField] = field(default_factory=list)
    is_bigendian: bool = False
    point_step: uint32 = 0
    row_step: uint32 = 0
    data: sequence[uint8] = field(default_factory=list)
    is_dense: bool = False


@dataclass
class PoseWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovariance_"):
    pose: Pose = field(default_factory=Pose)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
class Twist(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
    linear: Vector3 = field(default_factory=Vector3)
    angular: Vector3 = field(default_factory=Vector3)


@dataclass
class TwistWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::TwistWithCovariance_"):
    twist: Twist = field(default_factory=Twist)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
class Odometry(IdlStruct, typename="nav_msgs::msg::dds_::Odometry_"):
    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    pose: PoseWithCovariance = field(default_factory=PoseWithCovariance)
    twist: TwistWithCovariance = field(default_factory=TwistWithCovariance)


@dataclass
class MapMetaData(IdlStruct, typename="nav_msgs::msg::dds_::MapMetaData_"):
    map_load_time: Time = field(default_factory=Time)
    resolution: float32 = 0.0
    width: uint32 = 0
    height: uint32 = 0
    origin: Pose = field(default_factory=Pose)


@dataclass
class OccupancyGrid(IdlStruct, typename="nav_msgs::msg::dds_::OccupancyGrid_"):
    header: Header = field(default_factory=Header)
    info: MapMetaData = field(default_factory=MapMetaData)
    data: sequence[int8] = field(default_factory=list)


@dataclass
class Path(IdlStruct, typename="nav_msgs::msg::dds_::Path_"):
    header: Header = field(default_factory=Header)
    poses: sequence[PoseStamped] = field(default_factory=list)


@dataclass
class KeyValue(IdlStruct, typename="diagnostic_msgs::msg::dds_::KeyValue_"):
    key: str = ""
    value: str = ""


@dataclass
class DiagnosticStatus(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticStatus_"):
    level: uint8 = 0
    name: str = ""
    message: str = ""
    hardware_id: str = ""
    values: sequence[KeyValue] = field(default_factory=list)


@dataclass
class DiagnosticArray(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticArray_"):
    header: Header = field(default_factory=Header)
    status: sequence[DiagnosticStatus] = field(default_factory=list)


# ROS 2's QoS: sensor data best effort, the rest reliable, /map and /tf_static latched; XCDR1.
_XCDR1 = Policy.DataRepresentation(use_cdrv0_representation=True)
SENSOR = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(5), _XCDR1)
RELIABLE = Qos(Policy.Reliability.Reliable(max_blocking_time=100_000_000),
               Policy.History.KeepLast(10), _XCDR1)
LATCHED = Qos(Policy.Reliability.Reliable(max_blocking_time=100_000_000),
              Policy.Durability.TransientLocal, Policy.History.KeepLast(1), _XCDR1)

SCAN_HEADER = struct.Struct("<4sHHIdffff")  # the scan socket's JWSC message, version 1
LOOPBACK = '<CycloneDDS><Domain Id="any"><General><Interfaces><NetworkInterface name="lo"/>' \
           '</Interfaces></General></Domain></CycloneDDS>'
OUTPUTS = {"plan": ("rt/plan", Path, RELIABLE), "local_plan": ("rt/local_plan", Path, RELIABLE),
           "via_points": ("rt/via_points", PoseArray, RELIABLE),
           "map": ("rt/map", OccupancyGrid, LATCHED), "tf": ("rt/tf", TFMessage, RELIABLE),
           "tf_static": ("rt/tf_static", TFMessage, LATCHED),
           "diagnostics": ("rt/diagnostics", DiagnosticArray, RELIABLE),
           "odom": ("rt/odom", Odometry, SENSOR), "cmd_vel": ("rt/cmd_vel", Twist, RELIABLE)}


def stamp() -> Time:
    t = time.time()
    return Time(int(t), int((t % 1) * 1e9))


def yaw_q(yaw: float) -> Quaternion:
    return Quaternion(0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


class Peer:
    def __init__(self, domain: int, scan_port: int, points: bool) -> None:
        self.domain = Domain(domain, LOOPBACK)
        self.dp = DomainParticipant(domain)
        self.points = points
        self.scan_port = scan_port
        self.lock = threading.Lock()
        self.scans_sent = 0
        self.got: dict[str, int] = dict.fromkeys(OUTPUTS, 0)
        self.last: dict[str, dict] = {}
        self.frames: set[str] = set()
        self.readers = {k: DataReader(self.dp, Topic(self.dp, name, t), qos=q)
                        for k, (name, t, q) in OUTPUTS.items()}
        self.goal_w = DataWriter(self.dp, Topic(self.dp, "rt/goal_pose", PoseStamped),
                                 qos=RELIABLE)
        self.scan_w = DataWriter(self.dp, Topic(self.dp, "rt/scan", LaserScan), qos=SENSOR)
        self.cloud_w = DataWriter(self.dp, Topic(self.dp, "rt/points", PointCloud2), qos=SENSOR)

    # ------------------------------------------------------------------ the LiDAR relay
    def relay(self) -> None:
        while True:
            try:
                sock = socket.create_connection(("127.0.0.1", self.scan_port), timeout=1.0)
            except OSError:
                time.sleep(0.2)
                continue
            buf = bytearray()
            while True:
                chunk = sock.recv(65536)
                if not chunk:
                    break
                buf += chunk
                while len(buf) >= SCAN_HEADER.size:
                    _, _, n, _, _, amin, inc, rmin, rmax = SCAN_HEADER.unpack_from(buf)
                    size = SCAN_HEADER.size + 4 * n
                    if len(buf) < size:
                        break
                    ranges = list(struct.unpack_from(f"<{n}f", buf, SCAN_HEADER.size))
                    del buf[:size]
                    self.publish_scan(amin, inc, rmin, rmax, ranges)

    def publish_scan(self, amin, inc, rmin, rmax, ranges) -> None:
        if self.points:
            self.cloud_w.write(cloud(amin, inc, rmax, ranges))
        else:
            self.scan_w.write(LaserScan(Header(stamp(), "lidar"), amin,
                                        amin + inc * (len(ranges) - 1), inc, 0.0, 0.1, rmin,
                                        rmax, ranges, []))
        self.scans_sent += 1

    # ------------------------------------------------------------------ the bridge's outputs
    def listen(self) -> None:
        while True:
            for key, reader in self.readers.items():
                for msg in reader.take(N=50):
                    if not isinstance(msg, InvalidSample):  # (a writer went away)
                        self.note(key, msg)
            time.sleep(0.01)

    def note(self, key: str, msg) -> None:
        with self.lock:
            self.got[key] += 1
            if key in ("tf", "tf_static"):
                for tr in msg.transforms:
                    self.frames.add(f"{tr.header.frame_id}->{tr.child_frame_id}")
                    if tr.child_frame_id == "base_link":
                        self.last["base_link"] = {"x": tr.transform.translation.x,
                                                  "y": tr.transform.translation.y}
            elif key in ("plan", "local_plan", "via_points"):
                poses = msg.poses
                end = poses[-1].pose if key != "via_points" and poses else None
                self.last[key] = {"n": len(poses), "frame": msg.header.frame_id,
                                  "end": [end.position.x, end.position.y] if end else None}
            elif key == "map":
                info = msg.info
                self.last["map"] = {"width": info.width, "height": info.height,
                                    "resolution": info.resolution, "n": len(msg.data),
                                    "occupied": sum(1 for v in msg.data if v >= 50),
                                    "frame": msg.header.frame_id}
            elif key == "diagnostics":
                self.last["diagnostics"] = {s.name: {"level": s.level, "message": s.message,
                                                     **{kv.key: kv.value for kv in s.values}}
                                            for s in msg.status}

    # ------------------------------------------------------------------ goals and bad inputs
    def goal(self, x, y, yaw, frame="map", q=None, z=0.0) -> None:
        q = q or yaw_q(yaw)
        self.goal_w.write(PoseStamped(Header(stamp(), frame), Pose(Point(x, y, z), q)))

    def flood(self, n: int, x: float, y: float, yaw: float) -> float:
        """N random goals 1 ms apart, then (x, y, yaw); the seconds the flood took."""
        rng, start = random.Random(0), time.monotonic()
        for _ in range(n):
            self.goal(rng.uniform(-2.5, 2.5), rng.uniform(-2.5, 2.5), rng.uniform(-3, 3))
            time.sleep(0.001)
        self.goal(x, y, yaw)
        return time.monotonic() - start

    def bad_goal(self, kind: str) -> None:
        if kind == "nan":
            self.goal(float("nan"), 0.0, 0.0)
        elif kind == "zero_q":
            self.goal(0.0, -1.8, 0.0, q=Quaternion(0.0, 0.0, 0.0, 0.0))
        else:
            self.goal(0.0, -1.8, 0.0, frame="camera")

    def bad_scan(self) -> None:
        self.scan_w.write(LaserScan(Header(stamp(), "lidar"), -3.14, 3.14, 0.1, 0.0, 0.1, 0.1,
                                    6.0, [1.0] * 10, []))

    def bad_cloud(self, kind: str) -> None:
        msg = cloud(0.0, 0.1, 6.0, [1.0] * 8)
        if kind == "no_z":
            msg.fields = msg.fields[:2]
        else:
            msg.row_step += 4
        self.cloud_w.write(msg)

    def summary(self) -> dict:
        with self.lock:
            return {"event": "summary", "got": dict(self.got), "last": dict(self.last),
                    "frames": sorted(self.frames), "scans_sent": self.scans_sent}


def cloud(amin, inc, rmax, ranges) -> PointCloud2:
    """The planar scan as a PointCloud2 in the LiDAR frame (x, y, z float32, point_step 16)."""
    data = bytearray()
    for i, r in enumerate(ranges):
        if r < rmax:
            a = amin + inc * i
            data += struct.pack("<ffff", r * math.cos(a), r * math.sin(a), 0.0, 0.0)
    n = len(data) // 16
    fields = [PointField(k, 4 * i, 7, 1) for i, k in enumerate("xyz")]
    return PointCloud2(Header(stamp(), "lidar"), 1, n, fields, False, 16, 16 * n, list(data),
                       True)


def answer(obj: dict) -> None:
    print(json.dumps(obj), flush=True)


def main(argv: list[str]) -> int:
    peer = Peer(int(argv[0]), int(argv[1]), "--points" in argv)
    threading.Thread(target=peer.relay, daemon=True).start()
    threading.Thread(target=peer.listen, daemon=True).start()
    answer({"event": "ready"})
    for line in sys.stdin:
        cmd, *args = line.split()
        if cmd == "goal":
            peer.goal(*map(float, args[:3]), *args[3:])
        elif cmd == "flood":
            answer({"event": "done", "command": cmd,
                    "seconds": peer.flood(int(args[0]), *map(float, args[1:4]))})
            continue
        elif cmd == "bad_goal":
            peer.bad_goal(args[0])
        elif cmd == "bad_scan":
            peer.bad_scan()
        elif cmd == "bad_cloud":
            peer.bad_cloud(args[0])
        elif cmd == "sensor":
            peer.points = args[0] == "points"
        elif cmd == "summary":
            answer(peer.summary())
            continue
        elif cmd == "quit":
            return 0
        answer({"event": "done", "command": cmd})
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
