"""Publish and subscribe over DDS in this process, on a private domain on loopback."""

import os
import threading
import time

import numpy as np
import pytest
from cyclonedds.internal import InvalidSample

from jaxwheel.errors import ConfigError
from jaxwheel.ros2 import convert as c
from jaxwheel.ros2 import messages as m
from jaxwheel.ros2 import qos
from jaxwheel.ros2.node import Ros2Node, check_peers, cyclonedds_config
from jaxwheel.ros2.topics import TOPICS, dds_topic_name, topic_spec

DOMAIN = 100 + os.getpid() % 100  # not another test process's


@pytest.fixture(scope="module")
def node():
    with Ros2Node(DOMAIN, interface="lo") as n:
        yield n


def _wait(condition, timeout=5.0) -> bool:
    end = time.monotonic() + timeout
    while not (met := condition()) and time.monotonic() < end:
        time.sleep(0.005)
    return met


def test_publish_to_a_listener_and_a_poller(node):
    heard, lock = [], threading.Lock()

    def on_goal(msg):
        with lock:
            heard.append(msg)

    spec = topic_spec("goal_pose", "/test/goal_pose")
    listener = node.subscriber(spec.name, spec.type, spec.reader_qos, on_message=on_goal)
    poller = node.subscriber(spec.name, spec.type, spec.reader_qos)
    pub = node.publisher(spec.name, spec.type, spec.writer_qos)
    assert _wait(lambda: pub.matched() == 2)
    for i in range(3):
        pub.publish(c.pose_stamped_msg(float(i), 0.5, 0.25, 10.0 + i))
    assert _wait(lambda: len(heard) == 3)
    assert [g.pose.position.x for g in heard] == [0.0, 1.0, 2.0]
    latest = poller.latest()  # the newest wins; older ones are dropped
    np.testing.assert_allclose(c.pose_stamped_xytheta(latest), [2.0, 0.5, 0.25])
    assert poller.take() == []
    assert listener.failed == 0 and listener.matched() == 1


def test_latched_map_reaches_a_late_subscriber(node):
    pub = node.publisher("/test/map", m.OccupancyGrid, qos.LATCHED)
    from jaxwheel.maps.grid import OccupancyGrid

    grid = OccupancyGrid(np.array([[0, 100], [-1, 50]], np.int8), 0.1, (1.0, 2.0, 0.0))
    pub.publish(c.occupancy_grid_msg(grid, 3.0))
    late = node.subscriber("/test/map", m.OccupancyGrid, qos.LATCHED)
    got = []
    assert _wait(lambda: got.extend(late.take()) or got)
    np.testing.assert_array_equal(c.occupancy_grid(got[-1]).data, grid.data)


def test_a_failing_handler_is_counted_and_later_samples_still_come(node):
    calls = []

    def handler(msg):
        calls.append(msg)
        if len(calls) == 1:
            raise RuntimeError("boom")

    sub = node.subscriber("/test/cmd_vel", m.Twist, qos.DEFAULT, on_message=handler)
    pub = node.publisher("/test/cmd_vel", m.Twist, qos.DEFAULT)
    assert _wait(lambda: pub.matched() == 1)
    pub.publish(c.twist_msg(0.1, 0.0))
    assert _wait(lambda: len(calls) == 1)
    pub.publish(c.twist_msg(0.2, 0.0))
    assert _wait(lambda: len(calls) == 2)
    assert sub.failed == 1


def test_best_effort_reader_takes_from_a_reliable_writer_not_the_reverse(node):
    reliable_pub = node.publisher("/test/odom", m.Odometry, TOPICS["odom"].writer_qos)
    best_effort_sub = node.subscriber("/test/odom", m.Odometry, TOPICS["odom"].reader_qos)
    assert _wait(lambda: reliable_pub.matched() == 1)
    scan_pub = node.publisher("/test/scan", m.LaserScan, qos.SENSOR_DATA)
    node.subscriber("/test/scan", m.LaserScan, qos.DEFAULT)  # asks for more than offered
    time.sleep(0.05)
    assert scan_pub.matched() == 0 and best_effort_sub.matched() == 1


def test_names_and_bad_settings(node):  # (node: the domain already configured with "lo")
    assert dds_topic_name("/scan") == "rt/scan" == dds_topic_name("scan")
    assert dds_topic_name("/chair/points") == "rt/chair/points"
    for bad in ("", "/", "/9scan", "/a b", "//scan", "/a__b", None):
        with pytest.raises(ConfigError, match="topic name"):
            dds_topic_name(bad)
    with pytest.raises(ConfigError, match="topic kind"):
        topic_spec("laser")
    for bad in (-1, 233, "0", True):
        with pytest.raises(ConfigError, match="domain_id"):
            Ros2Node(bad)
    with pytest.raises(ConfigError, match="no such interface"):
        Ros2Node(DOMAIN, interface="nosuchif0")
    with pytest.raises(ConfigError, match="already configured"):
        Ros2Node(DOMAIN, interface="127.0.0.1")  # the module's node has "lo"
    assert 'address="10.0.0.2"' in cyclonedds_config("10.0.0.2")
    assert '<Peer address="127.0.0.1"/>' in cyclonedds_config(None, ("127.0.0.1",))
    for bad in ("bad_name", "", "10.0.0.5:0", "a b"):
        with pytest.raises(ConfigError, match="peers"):
            Ros2Node(DOMAIN, interface="lo", peers=(bad,))
    assert check_peers(["192.168.1.20", "chair-pc.local", "10.0.0.5:7410", "[fe80::1]:7410"])
    assert cyclonedds_config() is None


def test_one_type_per_topic(node):
    node.publisher("/test/plan", m.Path)
    with pytest.raises(ConfigError, match="already used with type Path"):
        node.subscriber("/test/plan", m.PoseArray)


LEAVING = {"tf": (m.TFMessage, qos.TF,
                   lambda: m.TFMessage([c.transform_stamped("map", "odom", 1.0, 0.0, 0.0, 1.0)])),
           # a flat-codec type (jaxwheel.ros2._codec): the notice's key decodes too
           "cmd_vel": (m.Twist, qos.DEFAULT, lambda: m.Twist(m.Vector3(0.3, 0.0, 0.0)))}


@pytest.mark.parametrize("kind", LEAVING)
def test_a_leaving_writer_is_no_message(node, kind):
    """DDS tells a reader that the last writer left with an invalid sample; take() and the
    handler never see it, and it is no undecodable sample."""
    msg_type, profile, make = LEAVING[kind]
    topic = f"/test/leaving_{kind}"
    heard = []
    filtered = node.subscriber(topic, msg_type, profile, on_message=heard.append)
    polled = node.subscriber(topic, msg_type, profile)
    raw = node.subscriber(topic, msg_type, profile)
    with Ros2Node(DOMAIN, interface="lo") as other:
        pub = other.publisher(topic, msg_type, profile)
        assert _wait(lambda: pub.matched() == 3)
        pub.publish(make())
        assert _wait(lambda: len(heard) == 1)
        got = []
        assert _wait(lambda: got.extend(polled.take()) or got)
        assert _wait(lambda: raw.take())  # no unread samples left: the notice comes alone
    assert got == [make()]
    assert _wait(lambda: raw.matched() == 0)
    time.sleep(0.05)
    assert any(isinstance(s, InvalidSample) for s in raw._reader.take(8))  # the notice exists
    assert polled.take() == []
    assert len(heard) == 1 and filtered.failed == 0
    assert filtered.undecodable == polled.undecodable == 0


def test_the_goal_reader_keeps_only_the_newest(node):
    spec = TOPICS["goal_pose"]
    sub = node.subscriber("/test/goals", spec.type, spec.reader_qos)
    pub = node.publisher("/test/goals", spec.type, spec.writer_qos)
    assert _wait(lambda: pub.matched() == 1)
    for i in range(50):
        pub.publish(c.pose_stamped_msg(float(i), 0.0, 0.0, 0.0))
    got = []
    assert _wait(lambda: got.extend(sub.take()) or (got and got[-1].pose.position.x == 49.0))
    assert len(got) < 50


def test_discovery_announces_ros2_names_and_qos(node):
    """What a ROS 2 participant learns about our writer over RTPS discovery."""
    from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsPublication
    from cyclonedds.qos import Policy

    with Ros2Node(DOMAIN, interface="lo") as other:
        other.publisher("/test/announced_map", m.OccupancyGrid, qos.LATCHED)
        reader = BuiltinDataReader(node.participant, BuiltinTopicDcpsPublication)
        found = []
        assert _wait(lambda: found.extend(s for s in reader.take(64)
                                          if s.topic_name == "rt/test/announced_map") or found)
    assert found[0].type_name == "nav_msgs::msg::dds_::OccupancyGrid_"
    assert Policy.Durability.TransientLocal in found[0].qos
    assert found[0].qos[Policy.Reliability].__class__ is Policy.Reliability.Reliable


def test_a_latched_sample_reaches_a_late_listener(node):
    """The sample a transient-local writer holds arrives while the reader is being created."""
    pub = node.publisher("/test/static", m.TFMessage, qos.LATCHED)
    pub.publish(m.TFMessage([c.transform_stamped("base_link", "lidar", 0.3, 0.0, 0.0, 0.0)]))
    heard = []
    sub = node.subscriber("/test/static", m.TFMessage, qos.LATCHED, on_message=heard.append)
    assert _wait(lambda: len(heard) == 1)
    assert heard[0].transforms[0].child_frame_id == "lidar" and sub.failed == 0
