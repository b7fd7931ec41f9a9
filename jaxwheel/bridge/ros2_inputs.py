"""ROS 2 input messages to the bridge's own inputs, checked (issue 22): ``sensor_msgs/LaserScan``
-> :class:`~jaxwheel.bridge.scan_link.ScanMessage`, ``sensor_msgs/PointCloud2`` ->
:class:`~jaxwheel.bridge.scan_link.CloudMessage` (the scan socket's two kinds, so both take the
socket's path from there on), ``geometry_msgs/PoseStamped`` -> a goal ``[x, y, qx, qy, qz, qw]``
in the map frame (then :func:`jaxwheel.bridge.inputs.parse_goal`'s checks), ``nav_msgs/Odometry``
-> a pose and velocity.

Anything malformed raises :class:`Ros2InputError` with one short line saying why; the ROS 2
thread logs it, ignores the message and reports the reason on ``/diagnostics``.
"""

from __future__ import annotations

import math

import numpy as np

from jaxwheel.bridge.scan_link import CloudMessage, ScanMessage

# sensor_msgs/PointField datatypes the x/y/z fields may have: FLOAT32, FLOAT64
_FLOAT_TYPES = {7: "f4", 8: "f8"}


class Ros2InputError(ValueError):
    """A ROS 2 message the bridge cannot use; the message says why (one short line)."""


def stamp_seconds(stamp) -> float:
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def _frame(header, allowed: tuple[str, ...], what: str) -> str:
    frame = header.frame_id
    if frame not in allowed:
        raise Ros2InputError(f"{what}: frame_id {frame!r} is not {' or '.join(map(repr, allowed))}")
    return frame


def scan_message(msg, lidar_frame: str, seq: int) -> ScanMessage:
    """A LaserScan in the LiDAR's frame -> the scan socket's message. ROS's no-return values
    (+inf, above range_max) become range_max (the socket's "no return": the beam clears);
    NaN, -inf and ranges below range_min carry nothing (NaN: the mapper skips them)."""
    _frame(msg.header, (lidar_frame,), "LaserScan")
    amin, amax, inc = float(msg.angle_min), float(msg.angle_max), float(msg.angle_increment)
    rmin, rmax = float(msg.range_min), float(msg.range_max)
    if not all(math.isfinite(v) for v in (amin, amax, inc, rmin, rmax)):
        raise Ros2InputError("LaserScan: non-finite angle_min/angle_max/angle_increment/range")
    if inc == 0.0 or not 0.0 <= rmin < rmax:
        raise Ros2InputError(f"LaserScan: angle_increment {inc:g} must be != 0 and 0 <= "
                             f"range_min {rmin:g} < range_max {rmax:g}")
    n = len(msg.ranges)
    expected = round((amax - amin) / inc) + 1
    if n == 0 or n != expected:
        raise Ros2InputError(f"LaserScan: {n} ranges, but angle_min {amin:.4g} .. angle_max "
                             f"{amax:.4g} in steps of {inc:.4g} rad make {expected}")
    ranges = np.asarray(msg.ranges, np.float32)
    out = np.where(ranges > rmax, np.float32(rmax), ranges)  # (+inf too)
    out = np.where(np.isnan(out) | (out < rmin), np.float32(np.nan), out).astype(np.float32)
    return ScanMessage(seq, stamp_seconds(msg.header.stamp), amin, inc, rmin, rmax, out)


def _xyz_offsets(msg) -> list[tuple[int, str]]:
    """(byte offset, numpy type) of the x, y, z fields, checked against point_step."""
    fields = {f.name: f for f in msg.fields}
    missing = [k for k in "xyz" if k not in fields]
    if missing:
        raise Ros2InputError(f"PointCloud2: no {'/'.join(missing)} field (fields: "
                             f"{[f.name for f in msg.fields]})")
    out = []
    for k in "xyz":
        f = fields[k]
        if f.datatype not in _FLOAT_TYPES or f.count not in (0, 1):
            raise Ros2InputError(f"PointCloud2: field {k} must be one FLOAT32 or FLOAT64, got "
                                 f"datatype {f.datatype} count {f.count}")
        kind = _FLOAT_TYPES[f.datatype]
        if f.offset + int(kind[1]) > msg.point_step:
            raise Ros2InputError(f"PointCloud2: field {k} at offset {f.offset} does not fit "
                                 f"point_step {msg.point_step}")
        out.append((int(f.offset), (">" if msg.is_bigendian else "<") + kind))
    return out


def _check_layout(msg) -> None:
    h, w, step, row = int(msg.height), int(msg.width), int(msg.point_step), int(msg.row_step)
    if step <= 0 or row < w * step:
        raise Ros2InputError(f"PointCloud2: row_step {row} < width {w} x point_step {step}")
    if len(msg.data) != h * row:
        raise Ros2InputError(f"PointCloud2: {len(msg.data)} bytes of data, height {h} x "
                             f"row_step {row} = {h * row}")


def cloud_message(msg, frames: dict[str, tuple[float, float, float, float]],
                  seq: int) -> CloudMessage:
    """A PointCloud2 -> the scan socket's cloud frame. ``frames``: frame_id -> its mount in
    base_link (x, y, z, yaw): the LiDAR's, and base_link's own (zeros)."""
    frame = _frame(msg.header, tuple(frames), "PointCloud2")
    offsets = _xyz_offsets(msg)
    _check_layout(msg)
    h, w, step, row = int(msg.height), int(msg.width), int(msg.point_step), int(msg.row_step)
    raw = np.frombuffer(msg.data, np.uint8).reshape(h, row)[:, :w * step].reshape(h * w, step)
    points = np.empty((h * w, 3), np.float32)
    for i, (off, kind) in enumerate(offsets):
        size = int(kind[2])
        points[:, i] = np.ascontiguousarray(raw[:, off:off + size]).view(kind)[:, 0]
    return CloudMessage(seq, stamp_seconds(msg.header.stamp), h, frames[frame], points)


def quaternion_yaw(q) -> tuple[float, ...]:
    return float(q.x), float(q.y), float(q.z), float(q.w)


def goal_pose(msg, map_frame: str, odom_frame: str, map_to_odom, max_abs_z: float) -> list:
    """A PoseStamped goal -> ``[x, y, qx, qy, qz, qw]`` in the map frame (from ``odom_frame``
    through ``map_to_odom``, the bridge's own REP-105 transform). NaN, a zero or non-planar
    quaternion, a goal off the floor: :class:`Ros2InputError` (the quaternion's unit norm and
    the map bounds are parse_goal's)."""
    frame = _frame(msg.header, (map_frame, odom_frame), "goal")
    p, q = msg.pose.position, msg.pose.orientation
    values = [float(p.x), float(p.y), float(p.z), *quaternion_yaw(q)]
    if not all(math.isfinite(v) for v in values):
        raise Ros2InputError(f"goal: non-finite pose {[round(v, 3) for v in values]}")
    if math.hypot(*values[3:]) < 1e-6:
        raise Ros2InputError("goal: zero quaternion (no orientation)")
    if abs(values[2]) > max_abs_z:
        raise Ros2InputError(f"goal: z = {values[2]:.3g} m is not on the floor "
                             f"(|z| <= {max_abs_z:g})")
    x, y, qx, qy, qz, qw = values[0], values[1], *values[3:]
    if frame == odom_frame and frame != map_frame:
        cx, cy, ct = (float(v) for v in map_to_odom)
        c, s = math.cos(ct), math.sin(ct)
        x, y = cx + c * x - s * y, cy + s * x + c * y
        hz, hw = math.sin(0.5 * ct), math.cos(0.5 * ct)  # q(map->odom) * q
        qx, qy, qz, qw = (hw * qx - hz * qy, hw * qy + hz * qx, hw * qz + hz * qw,
                          hw * qw - hz * qz)
    return [x, y, qx, qy, qz, qw]


def odometry_pose(msg, odom_frame: str, base_frame: str) -> tuple[np.ndarray, np.ndarray]:
    """A driver's nav_msgs/Odometry -> ((x, y, yaw) in its odom frame, (v, omega))."""
    _frame(msg.header, (odom_frame,), "odometry")
    if msg.child_frame_id != base_frame:
        raise Ros2InputError(f"odometry: child_frame_id {msg.child_frame_id!r} is not "
                             f"{base_frame!r}")
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    tw = msg.twist.twist
    values = [float(p.x), float(p.y), *quaternion_yaw(q), float(tw.linear.x), float(tw.angular.z)]
    if not all(math.isfinite(v) for v in values) or math.hypot(*values[2:6]) < 1e-6:
        raise Ros2InputError("odometry: non-finite pose or twist, or a zero quaternion")
    qx, qy, qz, qw = values[2:6]
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return np.array([values[0], values[1], yaw]), np.array(values[6:8])
