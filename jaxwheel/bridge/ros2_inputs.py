"""ROS 2 input messages to the bridge's own inputs (issue 22): ``sensor_msgs/LaserScan`` ->
:class:`~jaxwheel.bridge.scan_link.ScanMessage`, ``sensor_msgs/PointCloud2`` ->
:class:`~jaxwheel.bridge.scan_link.CloudMessage` (the scan socket's two kinds, so both take the
socket's path from there on), ``geometry_msgs/PoseStamped`` -> a goal ``[x, y, qx, qy, qz, qw]``
in the map frame (then :func:`jaxwheel.bridge.inputs.parse_goal`'s checks), ``nav_msgs/Odometry``
-> a pose and velocity.

The message checks and conversions are :mod:`jaxwheel.ros2.validate` and
:mod:`jaxwheel.ros2.convert`; here are the bridge's own rules on top: the frames (a scan in the
LiDAR's, a cloud in the LiDAR's or base_link, a goal in map or odom), the scan socket's
"no return" (exactly range_max), a goal on the floor and the odom -> map transform. Anything
unusable raises :class:`Ros2InputError` with one short line saying why; the ROS 2 thread logs
it, ignores the message and reports the reason on ``/diagnostics``.
"""

from __future__ import annotations

import math

import numpy as np

from jaxwheel.bridge.scan_link import CloudMessage, ScanMessage
from jaxwheel.ros2 import convert, validate


class Ros2InputError(ValueError):
    """A ROS 2 message the bridge cannot use; the message says why (one short line)."""


def _frame(header, allowed: tuple[str, ...], what: str) -> str:
    frame = header.frame_id.lstrip("/")  # (ROS 1 style "/lidar" names the same frame)
    if frame not in allowed:
        raise Ros2InputError(f"{what} frame_id {header.frame_id!r} is not "
                             f"{' or '.join(map(repr, allowed))}")
    return frame


def _check(problem: str | None) -> None:
    if problem:
        raise Ros2InputError(problem)


def scan_message(msg, lidar_frame: str, seq: int, now: float) -> ScanMessage:
    """A LaserScan in the LiDAR's frame -> the scan socket's message (``now``: arrival,
    monotonic). REP-117's no-return values (+inf, above range_max) become range_max, the
    socket's "no return" (the beam clears up to it); NaN, -inf and ranges below range_min carry
    nothing (NaN: the mapper skips them)."""
    _frame(msg.header, (lidar_frame,), "LaserScan")
    _check(validate.scan_problem(msg))
    scan = convert.scan_message(msg, seq, now)
    rmin, rmax = np.float32(scan.range_min), np.float32(scan.range_max)
    ranges = np.where(scan.ranges > rmax, rmax, scan.ranges)  # (+inf too)
    ranges = np.where(np.isnan(ranges) | (ranges < rmin), np.float32(np.nan), ranges)
    return scan._replace(ranges=ranges.astype(np.float32))


def cloud_message(msg, frames: dict[str, tuple[float, float, float, float]], seq: int,
                  now: float) -> CloudMessage:
    """A PointCloud2 -> the scan socket's cloud frame. ``frames``: frame_id -> its mount in
    base_link (x, y, z, yaw): the LiDAR's, and base_link's own (zeros)."""
    frame = _frame(msg.header, tuple(frames), "PointCloud2")
    _check(validate.cloud_problem(msg))
    return CloudMessage(seq, now, int(msg.height), frames[frame], convert.cloud_points(msg))


def goal_pose(msg, map_frame: str, odom_frame: str, map_to_odom, max_abs_z: float) -> list:
    """A PoseStamped goal -> ``[x, y, qx, qy, qz, qw]`` in the map frame (from ``odom_frame``
    through ``map_to_odom``, the bridge's own REP-105 transform); its z within ``max_abs_z`` of
    the floor (the quaternion's unit norm and the map bounds are parse_goal's)."""
    _check(validate.goal_problem(msg, map_frame, (odom_frame,)))
    p, q = msg.pose.position, msg.pose.orientation
    if abs(p.z) > max_abs_z:
        raise Ros2InputError(f"goal z = {p.z:.3g} m is not on the floor (|z| <= {max_abs_z:g})")
    x, y, qx, qy, qz, qw = float(p.x), float(p.y), float(q.x), float(q.y), float(q.z), float(q.w)
    if msg.header.frame_id.lstrip("/") != map_frame:  # odom: map -> odom composed with it
        cx, cy, ct = (float(v) for v in map_to_odom)
        c, s = math.cos(ct), math.sin(ct)
        x, y = cx + c * x - s * y, cy + s * x + c * y
        hz, hw = math.sin(0.5 * ct), math.cos(0.5 * ct)  # q(map -> odom) * q
        qx, qy, qz, qw = (hw * qx - hz * qy, hw * qy + hz * qx, hw * qz + hz * qw,
                          hw * qw - hz * qz)
    return [x, y, qx, qy, qz, qw]


def odometry_pose(msg, odom_frame: str, base_frame: str) -> tuple[np.ndarray, np.ndarray]:
    """A driver's nav_msgs/Odometry -> ((x, y, yaw) in its odom frame, (v, omega))."""
    _frame(msg.header, (odom_frame,), "odometry")
    if msg.child_frame_id.lstrip("/") != base_frame:
        raise Ros2InputError(f"odometry child_frame_id {msg.child_frame_id!r} is not "
                             f"{base_frame!r}")
    q = msg.pose.pose.orientation
    if math.hypot(q.x, q.y, q.z, q.w) < validate.MIN_QUATERNION_NORM:
        raise Ros2InputError("odometry orientation is a zero quaternion")
    pose, velocity = convert.odometry_arrays(msg)
    if not (np.all(np.isfinite(pose)) and np.all(np.isfinite(velocity))):
        raise Ros2InputError(f"odometry pose {pose.round(3).tolist()} or twist "
                             f"{velocity.round(3).tolist()} is not finite")
    return pose, velocity
