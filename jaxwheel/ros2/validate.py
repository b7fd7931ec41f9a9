"""Checks of incoming ROS 2 messages: None when usable, else one short reason (issue 22).

The bridge logs and ignores a message with a reason, and its diagnostics say why; these never
raise on any field values a remote publisher can send.
"""

import math

from jaxwheel.ros2 import messages as m
from jaxwheel.ros2.convert import FIELD_DTYPES

# A quaternion shorter than this has no direction to normalise (RViz sends unit ones).
MIN_QUATERNION_NORM = 1e-6
# LaserScan: ROS puts angle_max at the last beam, n - 1 steps from angle_min; some 360-degree
# drivers put it one step on (n steps). Both are accepted, within this many beams (float32
# angles of a few thousand beams round to ~1e-3 beam).
BEAM_COUNT_TOLERANCE = 0.01


def _finite(*values) -> bool:
    return all(math.isfinite(v) for v in values)


def goal_problem(msg: m.PoseStamped, map_frame: str = "map",
                 known_frames: tuple[str, ...] = ()) -> str | None:
    """A goal pose: in ``map_frame`` (or a frame in ``known_frames``, one the caller can
    transform from), finite, with a non-zero quaternion."""
    frame = msg.header.frame_id.lstrip("/")  # ROS 1 style "/map" names the same frame
    if frame != map_frame and frame not in known_frames:
        known = ", ".join(repr(f) for f in (map_frame, *known_frames))
        return f"goal frame_id {msg.header.frame_id!r} is not {known}"
    p, q = msg.pose.position, msg.pose.orientation
    if not _finite(p.x, p.y, p.z):
        return f"goal position ({p.x}, {p.y}, {p.z}) is not finite"
    if not _finite(q.x, q.y, q.z, q.w):
        return f"goal orientation ({q.x}, {q.y}, {q.z}, {q.w}) is not finite"
    if math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w) < MIN_QUATERNION_NORM:
        return "goal orientation is a zero quaternion"
    return None


def cloud_problem(msg: m.PointCloud2) -> str | None:
    """A cloud :func:`jaxwheel.ros2.convert.cloud_points` can read: x, y, z fields of a float
    type inside each point, and point_step, width, row_step and the data length consistent."""
    fields = {f.name: f for f in msg.fields}
    missing = [n for n in "xyz" if n not in fields]
    if missing:
        return (f"PointCloud2 has no field {', '.join(missing)} "
                f"(fields: {', '.join(fields) or 'none'})")
    for name in "xyz":
        f = fields[name]
        if f.datatype not in (m.PointField.FLOAT32, m.PointField.FLOAT64):
            return f"PointCloud2 field {name} has datatype {f.datatype}, expected float32 (7) or float64 (8)"
        size = int(FIELD_DTYPES[f.datatype][1:])
        if f.offset + size > msg.point_step:
            return (f"PointCloud2 field {name} (offset {f.offset}, {size} bytes) does not fit "
                    f"in point_step {msg.point_step}")
    if msg.row_step < msg.width * msg.point_step:
        return (f"PointCloud2 row_step {msg.row_step} < width {msg.width} x point_step "
                f"{msg.point_step}")
    if len(msg.data) != msg.row_step * msg.height:
        return (f"PointCloud2 data has {len(msg.data)} bytes, expected row_step {msg.row_step} "
                f"x height {msg.height} = {msg.row_step * msg.height}")
    return None


def scan_problem(msg: m.LaserScan) -> str | None:
    """A scan whose range count matches its angles (n - 1 or n increments from angle_min to
    angle_max, within :data:`BEAM_COUNT_TOLERANCE`), with finite angles, a non-zero increment, 0 <= range_min < range_max, and intensities empty
    or one per range."""
    n = len(msg.ranges)
    if n == 0:
        return "LaserScan has no ranges"
    if not _finite(msg.angle_min, msg.angle_max, msg.angle_increment) or msg.angle_increment == 0:
        return (f"LaserScan angles min {msg.angle_min}, max {msg.angle_max}, increment "
                f"{msg.angle_increment}: expected finite values and a non-zero increment")
    beams = (msg.angle_max - msg.angle_min) / msg.angle_increment + 1.0
    if not (n - BEAM_COUNT_TOLERANCE <= beams <= n + 1.0 + BEAM_COUNT_TOLERANCE):
        return (f"LaserScan has {n} ranges but its angles ({msg.angle_min:.6g} .. "
                f"{msg.angle_max:.6g} step {msg.angle_increment:.6g}) give {beams:.1f} beams")
    if not (_finite(msg.range_min) and 0.0 <= msg.range_min < msg.range_max):
        return (f"LaserScan range_min {msg.range_min}, range_max {msg.range_max}: expected "
                "0 <= range_min < range_max")
    if len(msg.intensities) not in (0, n):
        return f"LaserScan has {len(msg.intensities)} intensities for {n} ranges"
    return None
