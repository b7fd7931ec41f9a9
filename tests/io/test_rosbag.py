"""rosbag2/MCAP logs: written with BagWriter, read back with rosbags' Reader and deserialised."""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest
import yaml
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from jaxwheel.io.rosbag import BagError, BagWriter, quaternion_to_yaw, write_episode_bag

TS = get_typestore(Stores.ROS2_HUMBLE)


def read_all(path):
    out: dict[str, list] = {}
    meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    storage = meta["storage_identifier"]
    assert (path / meta["relative_file_paths"][0]).read_bytes()[:8] == b"\x89MCAP0\r\n"
    with Reader(path) as reader:
        for conn, ts, raw in reader.messages():
            out.setdefault(conn.topic, []).append((ts, conn.msgtype, TS.deserialize_cdr(raw, conn.msgtype)))
    return storage, out


def stamp(msg_header):
    return msg_header.stamp.sec * 1_000_000_000 + msg_header.stamp.nanosec


def test_streaming_writer_round_trip(tmp_path):
    path = tmp_path / "bag"
    ranges = np.array([1.0, 2.5, np.inf, 0.3], np.float32)
    with BagWriter(path, time_offset_ns=1_700_000_000_000_000_000) as bag:
        bag.write_odom(0.1, (1.0, -2.0, 3.0), (0.3, -0.1))
        bag.write_scan(0.15, -math.pi, math.pi / 2, ranges, 0.1, 20.0)
        bag.write_cmd_vel(0.2, 0.25, 0.05)
        bag.write_path("/plan", 0.3, np.array([[0, 0, 0], [1, 1, math.pi / 2]], float))
        bag.write_path("/local_plan", 0.3, np.array([[0.0, 0.0], [0.5, 0.1]]))
    assert not bag.is_open
    storage, msgs = read_all(path)
    assert storage == "mcap"
    assert {"/odom", "/tf", "/scan", "/cmd_vel", "/plan", "/local_plan"} <= set(msgs)

    ts, mtype, odom = msgs["/odom"][0]
    assert mtype == "nav_msgs/msg/Odometry"
    assert ts == stamp(odom.header) == 1_700_000_000_000_000_000 + 100_000_000
    assert odom.header.frame_id == "odom" and odom.child_frame_id == "base_link"
    p, q = odom.pose.pose.position, odom.pose.pose.orientation
    assert (p.x, p.y) == (1.0, -2.0)
    assert quaternion_to_yaw(q.x, q.y, q.z, q.w) == pytest.approx(3.0)
    assert odom.twist.twist.linear.x == 0.3 and odom.twist.twist.angular.z == -0.1
    tf = msgs["/tf"][0][2].transforms[0]
    assert (tf.header.frame_id, tf.child_frame_id) == ("odom", "base_link")

    scan = msgs["/scan"][0][2]
    np.testing.assert_array_equal(scan.ranges, ranges)
    assert scan.angle_min == pytest.approx(-math.pi) and scan.angle_increment == pytest.approx(
        math.pi / 2)
    assert scan.angle_max == pytest.approx(-math.pi + 3 * math.pi / 2)
    assert (scan.range_min, scan.range_max) == (pytest.approx(0.1), 20.0)
    assert scan.header.frame_id == "laser"

    twist = msgs["/cmd_vel"][0][2]
    assert (twist.linear.x, twist.angular.z) == (0.25, 0.05)

    plan = msgs["/plan"][0][2]
    assert plan.header.frame_id == "map" and len(plan.poses) == 2
    q = plan.poses[1].pose.orientation
    assert quaternion_to_yaw(q.x, q.y, q.z, q.w) == pytest.approx(math.pi / 2)
    assert msgs["/local_plan"][0][2].poses[1].pose.position.x == 0.5


def test_writer_refuses_existing_and_closed(tmp_path):
    path = tmp_path / "bag"
    with BagWriter(path) as bag:
        bag.write_cmd_vel(0.0, 0.0, 0.0)
    with pytest.raises(BagError, match="exists"):
        BagWriter(path).open()
    with pytest.raises(BagError, match="not open"):
        bag.write_cmd_vel(1.0, 0.0, 0.0)
    with BagWriter(path, overwrite=True) as bag2:
        with pytest.raises(BagError, match="finite"):
            bag2.write_cmd_vel(float("nan"), 0.0, 0.0)


def test_concurrent_streaming_from_threads(tmp_path):
    path = tmp_path / "bag"
    with BagWriter(path) as bag:
        def control():
            for k in range(200):
                bag.write_cmd_vel(k * 0.05, 0.1, 0.0)

        def planner():
            for k in range(20):
                bag.write_path("/plan", k * 0.5, np.zeros((5, 3)))

        threads = [threading.Thread(target=control), threading.Thread(target=planner)]
        for th in threads:
            th.start()
        for th in threads:
            th.join()
    _, msgs = read_all(path)
    assert len(msgs["/cmd_vel"]) == 200 and len(msgs["/plan"]) == 20


def test_episode_bag_from_record(tmp_path, record):
    counts = write_episode_bag(tmp_path / "ep", record)
    _, msgs = read_all(tmp_path / "ep")
    steps = record.steps
    assert counts["/odom"] == len(msgs["/odom"]) == steps
    assert len(msgs["/cmd_vel"]) == steps
    assert len(msgs["/plan"]) == len(record.plans)
    assert len(msgs["/local_plan"]) == sum(p is not None for p in record.prediction)
    assert len(msgs["/scan"]) == len(record.scans.t)
    assert len(msgs["/map"]) == 1
    grid = msgs["/map"][0][2]
    assert (grid.info.height, grid.info.width) == record.true_map.shape
    np.testing.assert_array_equal(grid.data.reshape(record.true_map.shape), record.true_map.data)
    # Messages come in time order and odometry carries the pose estimate.
    times = [ts for ts, _, _ in msgs["/odom"]]
    assert times == sorted(times)
    xs = np.array([m.pose.pose.position.x for _, _, m in msgs["/odom"]])
    np.testing.assert_allclose(xs, record.pose_est[:, 0])
    statics = {(m.transforms[0].header.frame_id, m.transforms[0].child_frame_id): m.transforms[0]
               for _, _, m in msgs["/tf_static"]}
    mount = statics[("base_link", "laser")].transform.translation
    assert (mount.x, mount.y) == (pytest.approx(0.6, abs=1e-6), pytest.approx(0.2, abs=1e-6))
    np.testing.assert_allclose(msgs["/scan"][3][2].ranges, record.scans.ranges[3])


def test_episode_bag_checks_shapes(tmp_path):
    with pytest.raises(BagError, match="commands"):
        write_episode_bag(tmp_path / "x", np.arange(3.0), np.zeros((3, 3)), np.zeros((3, 2)),
                          np.zeros((2, 2)))
