"""ROS 2 topic names on DDS and the topics jaxwheel speaks, with their types and QoS (issue 22).

ROS 2 puts topic ``/scan`` on the DDS topic ``rt/scan`` (``rt`` for "ROS topic"; services use
``rq``/``rr``). :data:`TOPICS` lists the default names; the bridge and the simulator let a user
rename each one, and a renamed topic keeps its kind's QoS (:func:`topic_spec`).
"""

import re
from dataclasses import dataclass

from cyclonedds.qos import Qos

from jaxwheel.errors import ConfigError
from jaxwheel.ros2 import messages as m
from jaxwheel.ros2 import qos

# A ROS 2 name: tokens of letters, digits and underscores joined by "/", not starting with a digit.
_NAME = re.compile(r"^/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*$")


def dds_topic_name(ros_name: str) -> str:
    """``/scan`` or ``scan`` -> ``rt/scan`` (names resolve in the root namespace)."""
    if not isinstance(ros_name, str) or not _NAME.match(ros_name) or "__" in ros_name:
        raise ConfigError(f"ROS 2 topic name {ros_name!r}: expected tokens of letters, digits and "
                          "'_' joined by '/' (e.g. '/scan', '/chair/points'), none starting "
                          "with a digit and no '__'")
    return "rt/" + ros_name.lstrip("/")


@dataclass(frozen=True)
class TopicSpec:
    """One topic: its default ROS name, message type and the QoS each side uses.

    ``reader_qos`` may ask for less than ``writer_qos`` offers (a best-effort reader of a sensor
    topic takes from reliable drivers as well as best-effort ones).
    """

    name: str
    type: type
    writer_qos: Qos
    reader_qos: Qos


def _spec(name, msg_type, writer_qos, reader_qos=None) -> TopicSpec:
    return TopicSpec(name, msg_type, writer_qos, writer_qos if reader_qos is None else reader_qos)


# key -> spec; the key is what configs name (``topics.scan: /front/scan``).
TOPICS: dict[str, TopicSpec] = {
    # inputs of the bridge (a LiDAR driver, a WHILL driver, RViz / Foxglove)
    "points": _spec("/points", m.PointCloud2, qos.SENSOR_DATA),
    "scan": _spec("/scan", m.LaserScan, qos.SENSOR_DATA),
    "odom": _spec("/odom", m.Odometry, qos.DEFAULT, qos.SENSOR_DATA),
    # a goal reader keeps only the newest: under a flood of goals the latest wins in DDS itself
    "goal_pose": _spec("/goal_pose", m.PoseStamped, qos.DEFAULT, qos.LATEST),
    # outputs
    "cmd_vel": _spec("/cmd_vel", m.Twist, qos.DEFAULT),
    "map": _spec("/map", m.OccupancyGrid, qos.LATCHED),
    "plan": _spec("/plan", m.Path, qos.DEFAULT),
    "local_plan": _spec("/local_plan", m.Path, qos.DEFAULT),
    "via_points": _spec("/via_points", m.PoseArray, qos.DEFAULT),
    "tf": _spec("/tf", m.TFMessage, qos.TF),
    "tf_static": _spec("/tf_static", m.TFMessage, qos.LATCHED),
    "diagnostics": _spec("/diagnostics", m.DiagnosticArray, qos.DEFAULT),
    "clock": _spec("/clock", m.Clock, qos.CLOCK),
}


def topic_spec(key: str, name: str | None = None) -> TopicSpec:
    """The spec of topic ``key`` (a key of :data:`TOPICS`), renamed to ``name`` if given."""
    if key not in TOPICS:
        raise ConfigError(f"ROS 2 topic kind {key!r}: expected one of {sorted(TOPICS)}")
    spec = TOPICS[key]
    if name is None or name == spec.name:
        return spec
    dds_topic_name(name)  # a clear error for a bad name, here rather than in DDS
    return TopicSpec(name, spec.type, spec.writer_qos, spec.reader_qos)
