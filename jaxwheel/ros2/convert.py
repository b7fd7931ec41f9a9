"""ROS 2 messages <-> jaxwheel's arrays and types (issue 22).

Poses are planar ``(x, y, theta)`` (REP-103: x forward, theta counter-clockwise from x); a ROS
pose's yaw is taken from its quaternion (normalised, so any non-zero quaternion gives a yaw;
:func:`jaxwheel.ros2.validate.goal_problem` rejects the ones a goal must not have). Grids follow
nav_msgs/OccupancyGrid exactly as :class:`jaxwheel.maps.grid.OccupancyGrid` does: row-major data,
row 0 at the origin (smallest y), -1 unknown, 0..100 occupancy in percent. Scans keep ROS's range
values (REP-117: +inf no return, -inf too close, NaN invalid); jaxwheel's mapper ignores beams
that are not finite or below ``range_min``.
"""

import math

import numpy as np

from jaxwheel.ros2 import messages as m

_NS = 1_000_000_000

# PointField datatype -> numpy type (sensor_msgs/PointField constants)
FIELD_DTYPES = {m.PointField.INT8: "i1", m.PointField.UINT8: "u1", m.PointField.INT16: "i2",
                m.PointField.UINT16: "u2", m.PointField.INT32: "i4", m.PointField.UINT32: "u4",
                m.PointField.FLOAT32: "f4", m.PointField.FLOAT64: "f8"}


# --- time ---------------------------------------------------------------------------------------

def time_msg(seconds: float) -> m.Time:
    """Seconds (e.g. time.time(), or simulated time) -> builtin_interfaces/Time."""
    total = int(round(float(seconds) * _NS))
    sec, nanosec = divmod(total, _NS)
    return m.Time(sec=sec, nanosec=nanosec)


def seconds(stamp: m.Time) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def header(stamp_s: float, frame_id: str) -> m.Header:
    return m.Header(stamp=time_msg(stamp_s), frame_id=frame_id)


# --- poses, twists, transforms -------------------------------------------------------------------

def yaw_quaternion(theta: float) -> m.Quaternion:
    return m.Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * theta), w=math.cos(0.5 * theta))


def quaternion_yaw(q: m.Quaternion) -> float:
    """Yaw (rad, (-pi, pi]) of a non-zero quaternion: its rotation's heading about z."""
    # atan2(2(wz + xy), 1 - 2(y^2 + z^2)) of the unit quaternion; this form is scale-free
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), q.w * q.w + q.x * q.x - q.y * q.y - q.z * q.z)


def pose_msg(x: float, y: float, theta: float, z: float = 0.0) -> m.Pose:
    return m.Pose(position=m.Point(x=float(x), y=float(y), z=float(z)),
                  orientation=yaw_quaternion(float(theta)))


def pose_xytheta(pose: m.Pose) -> np.ndarray:
    """geometry_msgs/Pose -> (3,) float64 x, y, theta."""
    return np.array([pose.position.x, pose.position.y, quaternion_yaw(pose.orientation)])


def pose_stamped_msg(x, y, theta, stamp_s: float, frame_id: str = "map") -> m.PoseStamped:
    return m.PoseStamped(header=header(stamp_s, frame_id), pose=pose_msg(x, y, theta))


def pose_stamped_xytheta(msg: m.PoseStamped) -> np.ndarray:
    """A goal (RViz's "2D Goal Pose", Foxglove's) -> (3,) x, y, theta in ``msg.header.frame_id``."""
    return pose_xytheta(msg.pose)


def path_msg(poses, stamp_s: float, frame_id: str = "map") -> m.Path:
    """(M, 3) x, y, theta -> nav_msgs/Path (each pose stamped like the path)."""
    head = header(stamp_s, frame_id)
    return m.Path(header=head, poses=[m.PoseStamped(header=head, pose=pose_msg(*p))
                                      for p in np.asarray(poses, float).reshape(-1, 3)])


def path_xytheta(msg: m.Path) -> np.ndarray:
    return np.array([pose_xytheta(p.pose) for p in msg.poses]).reshape(-1, 3)


def pose_array_msg(poses, stamp_s: float, frame_id: str = "map") -> m.PoseArray:
    return m.PoseArray(header=header(stamp_s, frame_id),
                       poses=[pose_msg(*p) for p in np.asarray(poses, float).reshape(-1, 3)])


def twist_msg(v: float, omega: float) -> m.Twist:
    """A planar command: forward speed (m/s) and yaw rate (rad/s), as /cmd_vel carries it."""
    return m.Twist(linear=m.Vector3(x=float(v)), angular=m.Vector3(z=float(omega)))


def twist_v_omega(msg: m.Twist) -> np.ndarray:
    return np.array([msg.linear.x, msg.angular.z])


def transform_stamped(parent: str, child: str, x: float, y: float, theta: float,
                      stamp_s: float, z: float = 0.0) -> m.TransformStamped:
    """``parent -> child`` (the child's pose in the parent frame), as /tf and /tf_static carry."""
    return m.TransformStamped(
        header=header(stamp_s, parent), child_frame_id=child,
        transform=m.Transform(translation=m.Vector3(x=float(x), y=float(y), z=float(z)),
                              rotation=yaw_quaternion(float(theta))))


def odometry_msg(pose, velocity, stamp_s: float, frame_id: str = "odom",
                 child_frame_id: str = "base_link") -> m.Odometry:
    """(3,) x, y, theta and (2,) v, omega -> nav_msgs/Odometry (twist in the child frame)."""
    out = m.Odometry(header=header(stamp_s, frame_id), child_frame_id=child_frame_id)
    out.pose.pose = pose_msg(*pose)
    out.twist.twist = twist_msg(*velocity)
    return out


def odometry_arrays(msg: m.Odometry) -> tuple[np.ndarray, np.ndarray]:
    """nav_msgs/Odometry -> ((3,) x, y, theta, (2,) v, omega)."""
    return pose_xytheta(msg.pose.pose), twist_v_omega(msg.twist.twist)


# --- scans and clouds ---------------------------------------------------------------------------

def laser_scan_arrays(msg: m.LaserScan) -> tuple[np.ndarray, np.ndarray]:
    """sensor_msgs/LaserScan -> (ranges (n,) float32 as sent, angles (n,) float32 sensor frame)."""
    ranges = np.asarray(msg.ranges, np.float32)
    angles = (msg.angle_min + msg.angle_increment * np.arange(len(ranges))).astype(np.float32)
    return ranges, angles


def laser_scan_msg(ranges, angle_min: float, angle_increment: float, range_min: float,
                   range_max: float, stamp_s: float, frame_id: str = "laser",
                   scan_time: float = 0.0) -> m.LaserScan:
    ranges = np.asarray(ranges, np.float32).ravel()
    return m.LaserScan(
        header=header(stamp_s, frame_id), angle_min=float(angle_min),
        angle_max=float(angle_min + angle_increment * max(len(ranges) - 1, 0)),
        angle_increment=float(angle_increment), scan_time=float(scan_time),
        range_min=float(range_min), range_max=float(range_max), ranges=ranges.tolist())


def scan_message(msg: m.LaserScan, seq: int, stamp: float):
    """sensor_msgs/LaserScan -> the bridge's :class:`~jaxwheel.bridge.scan_link.ScanMessage`
    (``stamp``: the receiver's monotonic time, as the scan link's messages carry)."""
    from jaxwheel.bridge.scan_link import ScanMessage

    ranges, _ = laser_scan_arrays(msg)
    return ScanMessage(seq=seq, stamp=stamp, angle_min=msg.angle_min,
                       angle_increment=msg.angle_increment, range_min=msg.range_min,
                       range_max=msg.range_max, ranges=ranges)


def cloud_msg(points, stamp_s: float, frame_id: str = "lidar") -> m.PointCloud2:
    """(N, 3) x, y, z -> an unorganised sensor_msgs/PointCloud2 of float32 x, y, z."""
    xyz = np.ascontiguousarray(np.asarray(points, "<f4").reshape(-1, 3))
    fields = [m.PointField(name=n, offset=4 * i, datatype=m.PointField.FLOAT32, count=1)
              for i, n in enumerate("xyz")]
    return m.PointCloud2(header=header(stamp_s, frame_id), height=1, width=len(xyz),
                         fields=fields, is_bigendian=False, point_step=12,
                         row_step=12 * len(xyz), data=xyz.tobytes(),
                         is_dense=bool(np.isfinite(xyz).all()))


def cloud_points(msg: m.PointCloud2) -> np.ndarray:
    """sensor_msgs/PointCloud2 -> (height * width, 3) float32 x, y, z (NaN rows kept).

    Any layout :func:`jaxwheel.ros2.validate.cloud_problem` accepts: other fields, padding in
    points and rows, either byte order, float32 or float64 coordinates."""
    order = ">" if msg.is_bigendian else "<"
    by_name = {f.name: f for f in msg.fields}
    dtype = np.dtype({"names": list("xyz"),
                      "formats": [order + FIELD_DTYPES[by_name[n].datatype] for n in "xyz"],
                      "offsets": [by_name[n].offset for n in "xyz"],
                      "itemsize": msg.point_step})
    data = np.frombuffer(bytes(msg.data), np.uint8)
    rows = data[:msg.row_step * msg.height].reshape(msg.height, msg.row_step)
    packed = np.ascontiguousarray(rows[:, :msg.width * msg.point_step]).reshape(-1)
    records = packed.view(dtype)
    return np.stack([records[n] for n in "xyz"], axis=-1).astype(np.float32, copy=False)


# --- maps ---------------------------------------------------------------------------------------

def occupancy_grid_msg(grid, stamp_s: float, frame_id: str = "map") -> m.OccupancyGrid:
    """:class:`jaxwheel.maps.grid.OccupancyGrid` -> nav_msgs/OccupancyGrid (same layout)."""
    data = np.ascontiguousarray(grid.data, np.int8)
    rows, cols = data.shape
    ox, oy, yaw = grid.origin
    info = m.MapMetaData(map_load_time=time_msg(stamp_s), resolution=float(grid.resolution),
                         width=cols, height=rows, origin=pose_msg(ox, oy, yaw))
    return m.OccupancyGrid(header=header(stamp_s, frame_id), info=info, data=data.tobytes())


def occupancy_grid(msg: m.OccupancyGrid):
    """nav_msgs/OccupancyGrid -> :class:`jaxwheel.maps.grid.OccupancyGrid` (a planar origin)."""
    from jaxwheel.maps.grid import OccupancyGrid

    data = np.frombuffer(bytes(msg.data), np.int8).reshape(msg.info.height, msg.info.width)
    return OccupancyGrid(data=data.copy(), resolution=msg.info.resolution,
                         origin=tuple(pose_xytheta(msg.info.origin)))


# --- diagnostics --------------------------------------------------------------------------------

def diagnostic_status(name: str, level: int, message: str, values: dict,
                      hardware_id: str = "") -> m.DiagnosticStatus:
    """One status; ``values`` become KeyValue strings (floats with 6 significant digits)."""
    def text(v) -> str:
        return f"{v:.6g}" if isinstance(v, float) else str(v)

    return m.DiagnosticStatus(level=int(level), name=name, message=message,
                              hardware_id=hardware_id,
                              values=[m.KeyValue(key=str(k), value=text(v))
                                      for k, v in values.items()])
