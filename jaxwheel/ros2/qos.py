"""ROS 2's QoS profiles per kind of topic, as cyclonedds Qos (issue 22).

The profiles are rclcpp's (rmw/qos_profiles.h and the tf2_ros / map_server choices):

=================  ===========  ===============  =====  ==========================================
profile            reliability  durability       depth  ROS 2 source
=================  ===========  ===============  =====  ==========================================
``SENSOR_DATA``    best effort  volatile         5      rmw_qos_profile_sensor_data
``DEFAULT``        reliable     volatile         10     rmw_qos_profile_default
``LATEST``         reliable     volatile         1      a reader that wants only the newest
``LATCHED``        reliable     transient local  1      map_server's /map, tf2_ros static TF
``TF``             reliable     volatile         100    tf2_ros::DynamicBroadcasterQoS
``CLOCK``          best effort  volatile         1      rclcpp::ClockQoS
=================  ===========  ===============  =====  ==========================================

DDS matches a writer and a reader when the writer offers at least what the reader asks: a
best-effort reader takes from a reliable writer (not the other way round), and a volatile reader
from a transient-local writer. Every profile pins XCDR1, the representation ROS 2 uses.
"""

from cyclonedds.qos import Policy, Qos
from cyclonedds.util import duration

# DDS's default for a reliable writer: how long write() may wait for room in the history.
MAX_BLOCKING_S = 0.1

_XCDR1 = Policy.DataRepresentation(use_cdrv0_representation=True)


def profile(reliable: bool, depth: int, transient_local: bool = False) -> Qos:
    """A keep-last QoS the way ROS 2 builds one."""
    reliability = (Policy.Reliability.Reliable(max_blocking_time=duration(seconds=MAX_BLOCKING_S))
                   if reliable else Policy.Reliability.BestEffort)
    durability = Policy.Durability.TransientLocal if transient_local else Policy.Durability.Volatile
    return Qos(reliability, durability, Policy.History.KeepLast(depth), _XCDR1)


SENSOR_DATA = profile(reliable=False, depth=5)
DEFAULT = profile(reliable=True, depth=10)
LATEST = profile(reliable=True, depth=1)
LATCHED = profile(reliable=True, depth=1, transient_local=True)
TF = profile(reliable=True, depth=100)
CLOCK = profile(reliable=False, depth=1)

PROFILES: dict[str, Qos] = {"sensor_data": SENSOR_DATA, "default": DEFAULT, "latest": LATEST,
                            "latched": LATCHED, "tf": TF, "clock": CLOCK}
