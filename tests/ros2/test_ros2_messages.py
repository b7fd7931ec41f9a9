"""Every ROS 2 message type of jaxwheel.ros2 serialises byte for byte as rosbags' CDR (the bytes
a ROS 2 bag holds, 4-byte encapsulation header included), over random messages."""

import dataclasses

import numpy as np
import pytest
from _ros2_strategies import BYTES_FIELDS, DTYPES, TYPESTORE, field_meta, messages, type_hints
from hypothesis import given, settings
from rosbags.typesys import Stores, get_typestore

from jaxwheel.ros2 import messages as m


def _scalar_name(meta) -> str | None:
    sub = field_meta(getattr(meta, "subtype", None))
    return sub if isinstance(sub, str) else None


def _rosbags_base(cls, field: str) -> str | None:
    """rosbags' base type name of a field ("byte", "uint8", ...), None for others."""
    for name, (kind, spec) in TYPESTORE.fielddefs[m.ros_type_name(cls)][1]:
        if name == field and kind.name == "BASE":
            return spec[0]
    return None


def to_rosbags(msg):
    """The same message as a rosbags dataclass (numpy arrays for primitive sequences)."""
    cls = type(msg)
    values = {}
    for name, annotation in type_hints(cls).items():
        value, meta = getattr(msg, name), field_meta(annotation)
        if (cls.__name__, name) in BYTES_FIELDS:
            value = np.frombuffer(value, DTYPES[_scalar_name(meta)])
        elif _scalar_name(meta):
            value = np.array(value, DTYPES[_scalar_name(meta)])
        elif isinstance(value, list):
            value = [to_rosbags(v) for v in value]
        elif dataclasses.is_dataclass(value):
            value = to_rosbags(value)
        elif _rosbags_base(cls, name) == "byte" and value > 127:
            value -= 256  # rosbags packs ROS "byte" signed; the octet on the wire is the same
        values[name] = value
    return TYPESTORE.types[m.ros_type_name(cls)](**values)


@pytest.mark.parametrize("name", sorted(m.ROS_TYPES))
def test_serialises_like_rosbags_and_decodes_back(name):
    cls = m.ROS_TYPES[name]

    @settings(max_examples=15)
    @given(messages(cls))
    def check(msg):
        ours = msg.serialize()
        theirs = bytes(TYPESTORE.serialize_cdr(to_rosbags(msg), name))
        assert ours == theirs
        # decode both ways: ours reads rosbags' bytes, rosbags reads ours (bytes again, so NaN
        # compares equal)
        assert cls.deserialize(theirs).serialize() == theirs
        assert bytes(TYPESTORE.serialize_cdr(TYPESTORE.deserialize_cdr(ours, name), name)) == ours

    check()


def test_dds_type_names_are_ros2s():
    assert m.LaserScan.__idl_typename__ == "sensor_msgs::msg::dds_::LaserScan_"
    assert m.TFMessage.__idl_typename__ == "tf2_msgs::msg::dds_::TFMessage_"
    assert set(m.ROS_TYPES) <= set(TYPESTORE.types)
    for name in ("sensor_msgs/msg/PointCloud2", "nav_msgs/msg/OccupancyGrid",
                 "diagnostic_msgs/msg/DiagnosticArray", "rosgraph_msgs/msg/Clock"):
        assert name in m.ROS_TYPES


def test_decoded_message_equals_the_original():
    cloud = m.PointCloud2(header=m.Header(m.Time(3, 4), "lidar"), height=1, width=2,
                          fields=[m.PointField("x", 0, m.PointField.FLOAT32, 1)], point_step=4,
                          row_step=8, data=bytes(range(8)), is_dense=True)
    back = m.PointCloud2.deserialize(cloud.serialize())
    assert back == cloud and isinstance(back.data, bytes)
    grid = m.OccupancyGrid(data=np.array([-1, 0, 100], np.int8).tobytes())
    assert np.frombuffer(m.OccupancyGrid.deserialize(grid.serialize()).data, np.int8).tolist() \
        == [-1, 0, 100]


def test_fast_codecs_are_in_place():
    """The faster codecs of jaxwheel.ros2._codec (a cyclonedds upgrade may silently undo them;
    the byte-equality test above checks what they write)."""
    from jaxwheel.ros2._codec import FlatStructMachine

    for cls in (m.Time, m.Header, m.Pose, m.Twist, m.Transform):
        assert isinstance(cls.__idl__.v1_machine, FlatStructMachine), cls
    assert isinstance(m.PointCloud2.deserialize(m.PointCloud2().serialize()).data, bytes)


@pytest.mark.parametrize("store", ["ROS2_FOXY", "ROS2_IRON", "ROS2_JAZZY", "ROS2_KILTED"])
def test_other_ros2_distributions_define_the_same_messages(store):
    other = get_typestore(getattr(Stores, store))
    assert [n for n in m.ROS_TYPES if other.fielddefs[n] != TYPESTORE.fielddefs[n]] == []
