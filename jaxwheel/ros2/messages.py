"""The ROS 2 message types jaxwheel speaks, as cyclonedds IDL structs (issue 22).

Each class is the ROS 2 message of the same name (ROS 2 Humble's .msg definitions, field for
field, in order) under the DDS type name ROS 2 gives it, ``<pkg>::msg::dds_::<Type>_``, so
cyclonedds' own XCDR1 serialisation is the ROS 2 wire format (what rmw_cyclonedds_cpp and
rmw_fastrtps_cpp put on the wire, and what a ROS 2 bag holds after its 4-byte CDR header);
tests/ros2/test_messages.py checks that byte for byte against rosbags.

Two fields hold ``bytes`` instead of a list of ints: PointCloud2.data (``uint8[]``) and
OccupancyGrid.data (``int8[]``). Their annotations stay the ROS sequences (the XTypes type
information cyclonedds announces); :mod:`jaxwheel.ros2._codec` gives them, and the structs of
one primitive size (Time, Pose, Twist, ...), faster codecs for the same bytes.
"""

# No `from __future__ import annotations`: cyclonedds resolves the field annotations at runtime.
from dataclasses import dataclass, field

from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float32, float64, int8, int32, sequence, uint8, uint32

from jaxwheel.ros2 import _codec

__all__ = [
    "ROS_TYPES", "Clock", "DiagnosticArray", "DiagnosticStatus", "Duration", "Header",
    "KeyValue", "LaserScan", "MapMetaData", "OccupancyGrid", "Odometry", "Path", "Point",
    "PointCloud2", "PointField", "Pose", "PoseArray", "PoseStamped", "PoseWithCovariance",
    "Quaternion", "Time", "Transform", "TransformStamped", "Twist", "TwistStamped",
    "TwistWithCovariance", "TFMessage", "Vector3", "ros_type_name",
]


def _zeros36() -> list[float]:
    return [0.0] * 36


# --- builtin_interfaces, std_msgs, rosgraph_msgs -----------------------------------------------

@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32 = 0
    nanosec: uint32 = 0


@dataclass
class Duration(IdlStruct, typename="builtin_interfaces::msg::dds_::Duration_"):
    sec: int32 = 0
    nanosec: uint32 = 0


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
class Clock(IdlStruct, typename="rosgraph_msgs::msg::dds_::Clock_"):
    clock: Time = field(default_factory=Time)


# --- geometry_msgs --------------------------------------------------------------------------------

@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0  # the .msg default: the identity rotation


@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


@dataclass
class PoseStamped(IdlStruct, typename="geometry_msgs::msg::dds_::PoseStamped_"):
    header: Header = field(default_factory=Header)
    pose: Pose = field(default_factory=Pose)


@dataclass
class PoseArray(IdlStruct, typename="geometry_msgs::msg::dds_::PoseArray_"):
    header: Header = field(default_factory=Header)
    poses: sequence[Pose] = field(default_factory=list)


@dataclass
class PoseWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovariance_"):
    pose: Pose = field(default_factory=Pose)
    covariance: array[float64, 36] = field(default_factory=_zeros36)


@dataclass
class Twist(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
    linear: Vector3 = field(default_factory=Vector3)
    angular: Vector3 = field(default_factory=Vector3)


@dataclass
class TwistStamped(IdlStruct, typename="geometry_msgs::msg::dds_::TwistStamped_"):
    header: Header = field(default_factory=Header)
    twist: Twist = field(default_factory=Twist)


@dataclass
class TwistWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::TwistWithCovariance_"):
    twist: Twist = field(default_factory=Twist)
    covariance: array[float64, 36] = field(default_factory=_zeros36)


@dataclass
class Transform(IdlStruct, typename="geometry_msgs::msg::dds_::Transform_"):
    translation: Vector3 = field(default_factory=Vector3)
    rotation: Quaternion = field(default_factory=Quaternion)


@dataclass
class TransformStamped(IdlStruct, typename="geometry_msgs::msg::dds_::TransformStamped_"):
    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    transform: Transform = field(default_factory=Transform)


# --- tf2_msgs --------------------------------------------------------------------------------------

@dataclass
class TFMessage(IdlStruct, typename="tf2_msgs::msg::dds_::TFMessage_"):
    transforms: sequence[TransformStamped] = field(default_factory=list)


# --- sensor_msgs -----------------------------------------------------------------------------------

@dataclass
class LaserScan(IdlStruct, typename="sensor_msgs::msg::dds_::LaserScan_"):
    header: Header = field(default_factory=Header)
    angle_min: float32 = 0.0
    angle_max: float32 = 0.0
    angle_increment: float32 = 0.0
    time_increment: float32 = 0.0
    scan_time: float32 = 0.0
    range_min: float32 = 0.0
    range_max: float32 = 0.0
    ranges: sequence[float32] = field(default_factory=list)
    intensities: sequence[float32] = field(default_factory=list)


@dataclass
class PointField(IdlStruct, typename="sensor_msgs::msg::dds_::PointField_"):
    # datatype constants of sensor_msgs/PointField
    INT8 = 1
    UINT8 = 2
    INT16 = 3
    UINT16 = 4
    INT32 = 5
    UINT32 = 6
    FLOAT32 = 7
    FLOAT64 = 8

    name: str = ""
    offset: uint32 = 0
    datatype: uint8 = 0
    count: uint32 = 0


@dataclass
class PointCloud2(IdlStruct, typename="sensor_msgs::msg::dds_::PointCloud2_"):
    header: Header = field(default_factory=Header)
    height: uint32 = 0
    width: uint32 = 0
    fields: sequence[PointField] = field(default_factory=list)
    is_bigendian: bool = False
    point_step: uint32 = 0
    row_step: uint32 = 0
    data: sequence[uint8] = b""  # bytes (see the module docstring)
    is_dense: bool = False


# --- nav_msgs -------------------------------------------------------------------------------------

@dataclass
class Odometry(IdlStruct, typename="nav_msgs::msg::dds_::Odometry_"):
    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    pose: PoseWithCovariance = field(default_factory=PoseWithCovariance)
    twist: TwistWithCovariance = field(default_factory=TwistWithCovariance)


@dataclass
class MapMetaData(IdlStruct, typename="nav_msgs::msg::dds_::MapMetaData_"):
    map_load_time: Time = field(default_factory=Time)
    resolution: float32 = 0.0
    width: uint32 = 0
    height: uint32 = 0
    origin: Pose = field(default_factory=Pose)


@dataclass
class OccupancyGrid(IdlStruct, typename="nav_msgs::msg::dds_::OccupancyGrid_"):
    header: Header = field(default_factory=Header)
    info: MapMetaData = field(default_factory=MapMetaData)
    data: sequence[int8] = b""  # bytes: int8, row-major from the origin cell


@dataclass
class Path(IdlStruct, typename="nav_msgs::msg::dds_::Path_"):
    header: Header = field(default_factory=Header)
    poses: sequence[PoseStamped] = field(default_factory=list)


# --- diagnostic_msgs ------------------------------------------------------------------------------

@dataclass
class KeyValue(IdlStruct, typename="diagnostic_msgs::msg::dds_::KeyValue_"):
    key: str = ""
    value: str = ""


@dataclass
class DiagnosticStatus(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticStatus_"):
    # level constants of diagnostic_msgs/DiagnosticStatus
    OK = 0
    WARN = 1
    ERROR = 2
    STALE = 3

    level: uint8 = 0  # ROS "byte"
    name: str = ""
    message: str = ""
    hardware_id: str = ""
    values: sequence[KeyValue] = field(default_factory=list)


@dataclass
class DiagnosticArray(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticArray_"):
    header: Header = field(default_factory=Header)
    status: sequence[DiagnosticStatus] = field(default_factory=list)


_ALL = (Time, Duration, Header, Clock, Vector3, Point, Quaternion, Pose, PoseStamped, PoseArray,
        PoseWithCovariance, Twist, TwistStamped, TwistWithCovariance, Transform,
        TransformStamped, TFMessage, LaserScan, PointField, PointCloud2, Odometry, MapMetaData,
        OccupancyGrid, Path, KeyValue, DiagnosticStatus, DiagnosticArray)


_codec.octets(PointCloud2, "data")
_codec.octets(OccupancyGrid, "data")
for _cls in _ALL:  # inner structs first: _ALL lists each after the ones it holds
    _codec.flatten(_cls)


def ros_type_name(cls: type) -> str:
    """``sensor_msgs::msg::dds_::LaserScan_`` -> ``sensor_msgs/msg/LaserScan`` (rosbags, ros2 CLI)."""
    pkg, msg, _, name = cls.__idl_typename__.split("::")
    return f"{pkg}/{msg}/{name.removesuffix('_')}"


ROS_TYPES: dict[str, type] = {ros_type_name(cls): cls for cls in _ALL}
