"""The bridge's and the simulator's ROS 2 messages, built from their numpy state (issue 22).

Poses are planar (x, y, yaw) in the frames the caller names; stamps are ROS time (seconds,
wall clock for the bridge, simulated time with ``/clock`` for the simulator).
"""

from __future__ import annotations

import math

import numpy as np

from jaxwheel.ros2 import messages as m


def ros_time(t: float) -> m.Time:
    sec = math.floor(t)
    return m.Time(int(sec), min(int(round((t - sec) * 1e9)), 999_999_999))


def header(t: float, frame: str) -> m.Header:
    return m.Header(ros_time(t), frame)


def yaw_quaternion(yaw: float) -> m.Quaternion:
    return m.Quaternion(0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))


def pose(x: float, y: float, yaw: float, z: float = 0.0) -> m.Pose:
    return m.Pose(m.Point(float(x), float(y), float(z)), yaw_quaternion(float(yaw)))


def path(t: float, frame: str, poses: np.ndarray) -> m.Path:
    """(M, 3) poses -> nav_msgs/Path (every pose stamped like the path)."""
    h = header(t, frame)
    return m.Path(h, [m.PoseStamped(h, pose(*p[:3])) for p in np.asarray(poses, float)])


def pose_array(t: float, frame: str, poses: np.ndarray) -> m.PoseArray:
    return m.PoseArray(header(t, frame), [pose(*p[:3]) for p in np.asarray(poses, float)])


def transform(t: float, parent: str, child: str, x: float, y: float, yaw: float,
              z: float = 0.0) -> m.TransformStamped:
    q = yaw_quaternion(float(yaw))
    return m.TransformStamped(header(t, parent), child,
                              m.Transform(m.Vector3(float(x), float(y), float(z)), q))


def odometry(t: float, odom_frame: str, base_frame: str, pose3: np.ndarray,
             velocity: np.ndarray) -> m.Odometry:
    v, w = (float(a) for a in velocity)
    return m.Odometry(header(t, odom_frame), base_frame,
                      m.PoseWithCovariance(pose(*pose3[:3])),
                      m.TwistWithCovariance(m.Twist(m.Vector3(v, 0.0, 0.0),
                                                    m.Vector3(0.0, 0.0, w))))


def twist(v: float, w: float) -> m.Twist:
    return m.Twist(m.Vector3(float(v), 0.0, 0.0), m.Vector3(0.0, 0.0, float(w)))


def occupancy_grid(t: float, frame: str, data: np.ndarray, resolution: float,
                   origin) -> m.OccupancyGrid:
    """(H, W) int8 occupancy, row 0 at the origin's y (jaxwheel's and ROS's order)."""
    h, w = data.shape
    info = m.MapMetaData(ros_time(t), float(resolution), int(w), int(h), pose(*origin))
    return m.OccupancyGrid(header(t, frame), info, np.ascontiguousarray(data, np.int8).tobytes())


def diagnostic_status(name: str, level: int, message: str, values: dict,
                      hardware_id: str = "") -> m.DiagnosticStatus:
    return m.DiagnosticStatus(int(level), name, message, hardware_id,
                              [m.KeyValue(str(k), _text(v)) for k, v in values.items()])


def _text(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}" if math.isfinite(value) else str(value)
    return str(value)
