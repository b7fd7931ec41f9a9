"""ROS 2 messages <-> jaxwheel arrays: clouds of any layout, grids, poses, scans, time."""

import math

import numpy as np
import pytest

from jaxwheel.maps.grid import OccupancyGrid
from jaxwheel.ros2 import convert as c
from jaxwheel.ros2 import messages as m


def _cloud(points, dtype, step, row_pad=0, height=1, big=False):
    """A cloud with x, y, z of ``dtype`` after a 4-byte intensity, ``step`` bytes per point."""
    order = ">" if big else "<"
    size = np.dtype(dtype).itemsize
    rec = np.dtype({"names": ["intensity", "x", "y", "z"],
                    "formats": [order + "f4"] + [order + dtype] * 3,
                    "offsets": [0, 4, 4 + size, 4 + 2 * size], "itemsize": step})
    width = len(points) // height
    rows = []
    for r in range(height):
        arr = np.zeros(width, rec)
        for i, n in enumerate("xyz"):
            arr[n] = points[r * width:(r + 1) * width, i]
        rows.append(arr.tobytes() + b"\xab" * row_pad)
    code = {"f4": m.PointField.FLOAT32, "f8": m.PointField.FLOAT64}[dtype]
    fields = [m.PointField("intensity", 0, m.PointField.FLOAT32, 1)] + [
        m.PointField(n, 4 + i * size, code, 1) for i, n in enumerate("xyz")]
    return m.PointCloud2(height=height, width=width, fields=fields, is_bigendian=big,
                         point_step=step, row_step=width * step + row_pad, data=b"".join(rows))


@pytest.mark.parametrize("dtype, step, row_pad, height, big", [
    ("f4", 16, 0, 1, False), ("f4", 32, 8, 3, False), ("f8", 28, 0, 2, True)])
def test_cloud_points_reads_any_layout(dtype, step, row_pad, height, big):
    points = np.random.default_rng(0).normal(size=(6, 3)).astype(np.float32)
    points[2] = np.nan  # a no-return row stays
    msg = m.PointCloud2.deserialize(_cloud(points, dtype, step, row_pad, height, big).serialize())
    got = c.cloud_points(msg)
    assert got.dtype == np.float32 and got.shape == (6, 3)
    np.testing.assert_array_equal(got, points)


def test_cloud_msg_round_trip():
    points = np.random.default_rng(1).uniform(-5, 5, size=(100, 3)).astype(np.float32)
    msg = c.cloud_msg(points, 12.5, "lidar")
    assert (msg.width, msg.height, msg.point_step, msg.row_step) == (100, 1, 12, 1200)
    assert msg.is_dense and msg.header.frame_id == "lidar"
    np.testing.assert_array_equal(c.cloud_points(m.PointCloud2.deserialize(msg.serialize())),
                                  points)
    assert len(c.cloud_points(c.cloud_msg(np.empty((0, 3)), 0.0))) == 0


def test_occupancy_grid_round_trip_keeps_ros_layout():
    data = np.full((3, 4), -1, np.int8)
    data[0, 1] = 100  # row 0 = the origin's row (smallest y)
    data[2, 3] = 37
    grid = OccupancyGrid(data=data, resolution=0.05, origin=(-1.0, 2.0, 0.25))
    msg = c.occupancy_grid_msg(grid, 7.0)
    assert (msg.info.width, msg.info.height) == (4, 3)
    assert np.frombuffer(msg.data, np.int8)[1] == 100  # row-major from the origin cell
    assert np.frombuffer(msg.data, np.int8)[2 * 4 + 3] == 37
    back = c.occupancy_grid(m.OccupancyGrid.deserialize(msg.serialize()))
    np.testing.assert_array_equal(back.data, data)
    assert back.resolution == pytest.approx(0.05)
    np.testing.assert_allclose(back.origin, grid.origin, atol=1e-12)


@pytest.mark.parametrize("theta", [0.0, 1.0, -2.5, math.pi, -math.pi + 1e-9])
def test_pose_yaw_round_trip(theta):
    x, y, th = c.pose_xytheta(c.pose_msg(1.5, -2.0, theta))
    assert (x, y) == (1.5, -2.0)
    assert math.isclose(math.remainder(th - theta, 2 * math.pi), 0.0, abs_tol=1e-12)


def test_yaw_of_an_unnormalised_quaternion():
    q = c.yaw_quaternion(0.7)
    scaled = m.Quaternion(3 * q.x, 3 * q.y, 3 * q.z, 3 * q.w)
    assert math.isclose(c.quaternion_yaw(scaled), 0.7, abs_tol=1e-12)


def test_time_stamps():
    assert c.time_msg(12.25) == m.Time(12, 250_000_000)
    assert c.time_msg(-0.5) == m.Time(-1, 500_000_000)  # nanosec stays in [0, 1e9)
    assert c.seconds(c.time_msg(1234.000000001)) == pytest.approx(1234.000000001, abs=1e-9)


def test_scan_conversions():
    ranges = np.array([1.0, np.inf, np.nan, 0.5], np.float32)
    msg = c.laser_scan_msg(ranges, -0.3, 0.2, 0.1, 30.0, 5.0)
    assert msg.angle_max == pytest.approx(-0.3 + 3 * 0.2)
    got, angles = c.laser_scan_arrays(m.LaserScan.deserialize(msg.serialize()))
    np.testing.assert_array_equal(got, ranges)  # REP-117 values kept
    np.testing.assert_allclose(angles, [-0.3, -0.1, 0.1, 0.3], atol=1e-6)
    scan = c.scan_message(msg, seq=4, stamp=99.0)
    assert scan.seq == 4 and scan.stamp == 99.0 and scan.range_max == 30.0
    np.testing.assert_allclose(scan.angles, angles)


def test_paths_twists_transforms_odometry():
    poses = np.array([[0.0, 0.0, 0.0], [1.0, 0.5, 0.3]])
    np.testing.assert_allclose(c.path_xytheta(c.path_msg(poses, 1.0)), poses, atol=1e-12)
    assert len(c.pose_array_msg(poses, 1.0).poses) == 2
    assert c.twist_v_omega(c.twist_msg(0.4, -0.2)).tolist() == [0.4, -0.2]
    tf = c.transform_stamped("map", "odom", 1.0, 2.0, 0.5, 3.0)
    assert (tf.header.frame_id, tf.child_frame_id) == ("map", "odom")
    pose, vel = c.odometry_arrays(c.odometry_msg([1.0, 2.0, 0.1], [0.3, 0.05], 4.0))
    np.testing.assert_allclose(pose, [1.0, 2.0, 0.1], atol=1e-12)
    np.testing.assert_allclose(vel, [0.3, 0.05])
    status = c.diagnostic_status("bridge", m.DiagnosticStatus.WARN, "late", {"rate_hz": 19.87654321, "n": 3})
    assert [(kv.key, kv.value) for kv in status.values] == [("rate_hz", "19.8765"), ("n", "3")]
