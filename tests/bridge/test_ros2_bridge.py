"""The bridge's ROS 2 side in process (issue 22): PointCloud2 frames and a ROS WHILL driver's
/odom in, Twist on /cmd_vel out (``ros2.cmd_vel_out``), bad inputs ignored with the reason in
/diagnostics; the message checks of jaxwheel.bridge.ros2_inputs; the config's rules. The
bridge's threads are not needed: a stand-in gives BridgeRos2 what it reads of a Bridge. The
end-to-end run with the chair simulator is test_ros2_e2e.py."""

import math
import os
import struct
import time
from types import SimpleNamespace

import numpy as np
import pytest

from jaxwheel.bridge.config import BridgeConfig, load_config
from jaxwheel.bridge.inputs import SharedInputs
from jaxwheel.bridge.manifest import ChairGeometry
from jaxwheel.bridge.ros2_bridge import BridgeRos2
from jaxwheel.bridge.ros2_drive import Ros2DriveLink
from jaxwheel.bridge.ros2_inputs import Ros2InputError, goal_pose, scan_message
from jaxwheel.bridge.scan_link import CloudMessage
from jaxwheel.errors import ConfigError
from jaxwheel.ros2 import messages as m
from jaxwheel.ros2.node import Ros2Node
from jaxwheel.ros2.topics import topic_spec

DOMAIN = 120 + (os.getpid() * 7 + 30) % 100  # private: parallel runs on the host do not meet
INITIAL = (1.0, 2.0, math.pi / 2)
CHAIR = ChairGeometry(0.1325, 0.496, 0.6, 0.2, 0.0)


class StandIn:
    """What BridgeRos2 reads and calls of a jaxwheel.bridge.node.Bridge."""

    def __init__(self, cfg: BridgeConfig) -> None:
        self.cfg, self.robot = cfg, CHAIR
        self.inputs = SharedInputs(cfg.initial_pose)
        self.priorities = SimpleNamespace(set_realtime=lambda *a: None)
        self.watchdog = SimpleNamespace(stops=[], faulted=False)
        self.goals = SimpleNamespace(status="", reached=0)
        self.timer, self.link_error = None, ""
        self.scans, self.odometry, self.events, self.goals_set = [], [], [], []
        self.link = Ros2DriveLink(cfg.initial_pose, self.on_odometry)
        self.link.open()

    def on_odometry(self, pose, velocity, now):
        self.odometry.append((pose, velocity))

    def _on_scan(self, msg, now):
        self.scans.append(msg)

    def event(self, kind, message, **fields):
        self.events.append((kind, message))

    def set_goal(self, goal):
        self.goals_set.append(goal)

    def fault(self):
        return ""


def cloud(points: np.ndarray, frame: str = "lidar") -> m.PointCloud2:
    """x, y, z float32 and an intensity, point_step 16."""
    data = b"".join(struct.pack("<ffff", *p, 7.0) for p in points)
    fields = [m.PointField(k, 4 * i, m.PointField.FLOAT32, 1) for i, k in
              enumerate(("x", "y", "z", "intensity"))]
    return m.PointCloud2(m.Header(frame_id=frame), 1, len(points), fields, False, 16,
                         16 * len(points), data, True)


def until(predicate, what: str, timeout: float = 10.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.02)
    raise AssertionError(f"no {what} within {timeout} s")


@pytest.fixture
def side():
    cfg = load_config(BridgeConfig, None, [
        "ros2.enabled=true", f"ros2.domain_id={DOMAIN}", "ros2.interface=lo",
        "ros2.sensor=points", "ros2.cmd_vel_out=true", "watchdog.scan_stale_s=1.0",
        f"initial_pose=[{INITIAL[0]},{INITIAL[1]},{INITIAL[2]}]"])
    bridge = StandIn(cfg)
    ros2 = BridgeRos2(bridge)
    peer = Ros2Node(DOMAIN, "lo")
    ros2.start()
    yield bridge, ros2, peer
    ros2.stop()
    peer.close()


def publisher(peer, key):
    spec = topic_spec(key)
    return peer.publisher(spec.name, spec.type, spec.writer_qos)


def test_clouds_odometry_and_cmd_vel_over_dds(side):
    bridge, ros2, peer = side
    points, odom, twist = (publisher(peer, "points"), publisher(peer, "odom"),
                           peer.subscriber("/cmd_vel", m.Twist, topic_spec("cmd_vel").reader_qos))
    until(lambda: points.matched() and odom.matched() and twist.matched(), "DDS match")
    xyz = np.array([[1.0, 0.5, -0.8], [2.0, -1.0, 0.3], [np.nan, np.nan, np.nan]], np.float32)
    bad = [cloud(xyz), cloud(xyz), cloud(xyz), cloud(xyz, frame="camera")]
    bad[0].fields = bad[0].fields[:2]  # no z
    bad[1].row_step += 4  # data shorter than height x row_step
    bad[2].point_step = 8  # z and intensity beyond the point
    for msg in (*bad, cloud(xyz)):
        points.publish(msg)
    scan = until(lambda: bridge.scans[-1] if bridge.scans else None, "cloud frame")
    assert isinstance(scan, CloudMessage) and scan.rings == 1
    np.testing.assert_array_equal(scan.points, xyz)
    assert scan.mount == (CHAIR.lidar_x, CHAIR.lidar_y, CHAIR.lidar_z, CHAIR.lidar_yaw)
    counts = until(lambda: ros2.counts["points"] if ros2.counts["points"].ignored == 4 else None,
                   "four bad clouds counted")
    assert counts.received == 5 and "frame_id 'camera'" in counts.last_ignored
    inputs = ros2.diagnostics(time.monotonic()).status[1]
    values = {kv.key: kv.value for kv in inputs.values}
    assert values["points_ignored"] == "4" and inputs.level == 1
    assert inputs.message == counts.last_ignored

    # The driver's odometry, 1 m ahead in its own frame: the bridge's odom frame starts at
    # initial_pose, facing +y.
    odom.publish(m.Odometry(m.Header(frame_id="odom"), "base_link", m.PoseWithCovariance(
        m.Pose(m.Point(1.0, 0.0, 0.0))), m.TwistWithCovariance(m.Twist(m.Vector3(0.2)))))
    pose, velocity = until(lambda: bridge.odometry[-1] if bridge.odometry else None, "odometry")
    np.testing.assert_allclose(pose, [1.0, 3.0, math.pi / 2], atol=1e-9)
    np.testing.assert_allclose(velocity, [0.2, 0.0])

    bridge.link.send_velocity(0.3, -0.1)  # the control thread: a store and a wake-up
    sent = until(lambda: twist.take(), "Twist")[-1]
    assert (sent.linear.x, sent.angular.z) == pytest.approx((0.3, -0.1))
    bridge.link.release()  # at shutdown: zero at once, on the caller's thread
    sent = until(lambda: twist.take(), "zero Twist")[-1]
    assert (sent.linear.x, sent.angular.z) == (0.0, 0.0)


def laser(n: int, amin=-math.pi, inc=math.pi / 180, frame="lidar", ranges=None) -> m.LaserScan:
    return m.LaserScan(m.Header(frame_id=frame), amin, amin + inc * (n - 1), inc, 0.0, 0.1, 0.1,
                       10.0, list(ranges if ranges is not None else [1.0] * n), [])


def test_laser_scans_are_checked_and_their_no_returns_kept():
    ok = scan_message(laser(4, ranges=[math.inf, 20.0, 0.05, 2.0]), "lidar", 3, 7.5)
    assert (ok.seq, ok.stamp) == (3, 7.5) and ok.range_max == pytest.approx(10.0)
    np.testing.assert_array_equal(ok.ranges[[0, 1, 3]], np.float32([10.0, 10.0, 2.0]))
    assert np.isnan(ok.ranges[2])  # below range_min: no information
    short = laser(360)
    short.ranges = short.ranges[:300]
    for msg, needle in ((short, "has 300 ranges but"), (laser(3, frame="base"), "frame_id 'base'"),
                        (laser(3, inc=0.0), "non-zero increment")):
        with pytest.raises(Ros2InputError, match=needle):
            scan_message(msg, "lidar", 0, 0.0)


def test_goal_poses_are_checked_and_odom_goals_moved_to_the_map():
    def goal(x, y, q=(0.0, 0.0, 0.0, 1.0), frame="map", z=0.0):
        return m.PoseStamped(m.Header(frame_id=frame), m.Pose(m.Point(x, y, z),
                                                              m.Quaternion(*q)))

    # map -> odom: 1 m along x, turned a quarter: odom's (1, 0) facing x is map's (1, 1)
    # facing y.
    x, y, *q = goal_pose(goal(1.0, 0.0, frame="odom"), "map", "odom", (1.0, 0.0, math.pi / 2),
                         0.5)
    assert (x, y) == pytest.approx((1.0, 1.0))
    assert 2 * math.atan2(q[2], q[3]) == pytest.approx(math.pi / 2)
    for msg, needle in ((goal(math.nan, 0.0), "not finite"),
                        (goal(0.0, 0.0, q=(0.0, 0.0, 0.0, 0.0)), "zero quaternion"),
                        (goal(0.0, 0.0, frame="base_link"), "frame_id 'base_link'"),
                        (goal(0.0, 0.0, z=1.5), "not on the floor")):
        with pytest.raises(Ros2InputError, match=needle):
            goal_pose(msg, "map", "odom", (0.0, 0.0, 0.0), 0.5)


@pytest.mark.parametrize("overrides, field", [
    (["ros2.sensor=lidar"], "ros2.sensor"),
    (["ros2.enabled=true", "scan_port=5000"], "ros2.sensor"),
    (["ros2.enabled=true", "ros2.cmd_vel_out=true", "port=/dev/ttyUSB0"], "port"),
    (["ros2.domain_id=300"], "ros2.domain_id"),
    (["ros2.peers=[192.168.1.20,bad_name]"], "ros2.peers"),
    (["ros2.peers=[10.0.0.5:70000]"], "ros2.peers"),
    (["ros2.scan_topic=scan"], "ros2.scan_topic"),
    (["ros2.enabled=true", "watchdog.scan_stale_s=0"], "watchdog.scan_stale_s"),
])
def test_bad_ros2_settings_name_the_field(overrides, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        load_config(BridgeConfig, None, overrides)


@pytest.mark.parametrize("override, field", [("ros2.peers=1.2.3.4", "ros2.peers"),
                                             ("ros2.domain_id=abc", "ros2.domain_id")])
def test_a_value_of_the_wrong_type_is_one_line_naming_the_field(override, field):
    with pytest.raises(ConfigError) as err:
        load_config(BridgeConfig, None, [override])
    assert str(err.value).startswith(f"{field}: ") and "\n" not in str(err.value)
