"""The bad input issue 22 lists gets a reason; good input gets None."""

import math

import numpy as np
import pytest
from _ros2_strategies import messages
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxwheel.ros2 import convert as c
from jaxwheel.ros2 import messages as m
from jaxwheel.ros2 import validate as v


def _goal(frame="map", x=1.0, q=(0.0, 0.0, 0.0, 1.0)):
    return m.PoseStamped(header=m.Header(frame_id=frame),
                         pose=m.Pose(position=m.Point(x, 2.0, 0.0), orientation=m.Quaternion(*q)))


def test_goals():
    assert v.goal_problem(_goal()) is None
    assert v.goal_problem(_goal("/map")) is None
    assert "frame_id 'odom'" in v.goal_problem(_goal("odom"))
    assert v.goal_problem(_goal("odom"), known_frames=("odom",)) is None
    assert "not finite" in v.goal_problem(_goal(x=math.nan))
    assert "not finite" in v.goal_problem(_goal(q=(0.0, 0.0, math.inf, 1.0)))
    assert "zero quaternion" in v.goal_problem(_goal(q=(0.0, 0.0, 0.0, 0.0)))


def test_clouds():
    good = c.cloud_msg(np.zeros((4, 3)), 0.0)
    assert v.cloud_problem(good) is None
    no_z = c.cloud_msg(np.zeros((4, 3)), 0.0)
    no_z.fields = no_z.fields[:2]
    assert "no field z" in v.cloud_problem(no_z)
    short_step = c.cloud_msg(np.zeros((4, 3)), 0.0)
    short_step.point_step = 10  # z at offset 8 needs 12
    assert "point_step 10" in v.cloud_problem(short_step)
    wide = c.cloud_msg(np.zeros((4, 3)), 0.0)
    wide.width = 5
    assert "row_step 48 < width 5" in v.cloud_problem(wide)
    truncated = c.cloud_msg(np.zeros((4, 3)), 0.0)
    truncated.data = truncated.data[:-1]
    assert "47 bytes" in v.cloud_problem(truncated)
    ints = c.cloud_msg(np.zeros((4, 3)), 0.0)
    ints.fields[0].datatype = m.PointField.INT32
    assert "datatype 5" in v.cloud_problem(ints)


def _scan(n, amin=-1.0, amax=1.0, **kw):
    kw = {"range_min": 0.1, "range_max": 20.0, **kw}
    return m.LaserScan(angle_min=amin, angle_max=amax, angle_increment=(amax - amin) / 10,
                       ranges=[1.0] * n, **kw)


@pytest.mark.parametrize("n", [11, 10])  # ROS's n - 1 steps; a 360-degree driver's n steps
def test_scans_that_match_their_angles(n):
    assert v.scan_problem(_scan(n)) is None


def test_bad_scans():
    assert "12 ranges" in v.scan_problem(_scan(12))
    assert "8 ranges" in v.scan_problem(_scan(8))
    assert "no ranges" in v.scan_problem(_scan(0))
    assert "non-zero increment" in v.scan_problem(_scan(11, amin=1.0, amax=1.0))
    assert v.scan_problem(_scan(11, amin=1.0, amax=-1.0)) is None  # clockwise: increment < 0
    backwards = _scan(11)
    backwards.angle_increment = -backwards.angle_increment
    assert "give -9.0 beams" in v.scan_problem(backwards)
    bad_limits = _scan(11)
    bad_limits.range_min = 30.0
    assert "range_min" in v.scan_problem(bad_limits)
    assert "intensities" in v.scan_problem(_scan(11, intensities=[1.0] * 3))
    assert v.scan_problem(_scan(11, intensities=[1.0] * 11)) is None
    assert "expected finite" in v.scan_problem(_scan(11, amin=math.nan))
    assert "range_min" in v.scan_problem(_scan(11, range_min=math.nan))


@st.composite
def cloud_layouts(draw):
    """A random valid PointCloud2 layout and its points: x, y, z of float32 or float64 in any
    order among other fields, padding in points and rows, either byte order."""
    height, width = draw(st.integers(0, 3)), draw(st.integers(0, 5))
    kinds = draw(st.lists(st.sampled_from(["f4", "f8"]), min_size=3, max_size=3))
    extra = draw(st.integers(0, 2))  # other float32 fields (intensity, ...)
    names = draw(st.permutations(["x", "y", "z"] + [f"e{i}" for i in range(extra)]))
    offsets, offset = {}, 0
    for name in names:
        size = 8 if name in "xyz" and kinds["xyz".index(name)] == "f8" else 4
        offset += draw(st.integers(0, 3))  # unaligned fields are legal in PointCloud2
        offsets[name] = (offset, size)
        offset += size
    step = offset + draw(st.integers(0, 5))
    row_pad = draw(st.integers(0, 7))
    big = draw(st.booleans())
    points = np.asarray(draw(st.lists(
        st.tuples(*[st.floats(-1e3, 1e3, width=32)] * 3), min_size=height * width,
        max_size=height * width)), np.float32).reshape(-1, 3)
    data = bytearray((width * step + row_pad) * height)
    order = ">" if big else "<"
    for k, p in enumerate(points):
        base = (k // width) * (width * step + row_pad) + (k % width) * step
        for axis, name in enumerate("xyz"):
            at, size = offsets[name]
            code = order + ("f8" if size == 8 else "f4")
            data[base + at:base + at + size] = np.array(p[axis], code).tobytes()
    fields = [m.PointField(n, offsets[n][0], m.PointField.FLOAT64 if offsets[n][1] == 8
                           else m.PointField.FLOAT32, 1) for n in names]
    msg = m.PointCloud2(height=height, width=width, fields=fields, is_bigendian=big,
                        point_step=step, row_step=width * step + row_pad, data=bytes(data))
    return msg, points


@given(cloud_layouts(), st.sampled_from(["none", "field", "point_step", "row_step", "data"]))
def test_cloud_layouts_read_or_are_refused(layout, damage):
    msg, points = layout
    if damage == "none":
        assert v.cloud_problem(msg) is None
        np.testing.assert_array_equal(c.cloud_points(msg), points)
        return
    if damage == "field":
        msg.fields = [f for f in msg.fields if f.name != "y"]
    elif damage == "point_step":  # the last coordinate no longer fits
        msg.point_step = max(f.offset + (8 if f.datatype == m.PointField.FLOAT64 else 4)
                             for f in msg.fields if f.name in "xyz") - 1
        msg.row_step = msg.width * msg.point_step
        msg.data = bytes(msg.row_step * msg.height)
    elif damage == "row_step":
        msg.width += 1
    else:
        msg.data += b"\0"
    if damage == "row_step" and msg.row_step >= msg.width * msg.point_step:
        return  # the row padding had room for one more point: still a valid cloud
    assert v.cloud_problem(msg)


@settings(max_examples=20)
@given(messages(m.PoseStamped), messages(m.PointCloud2), messages(m.LaserScan))
def test_any_field_values_give_none_or_a_reason(goal, cloud, scan):
    """What a remote publisher can send never raises here; a cloud that passes is readable."""
    for problem in (v.goal_problem(goal), v.cloud_problem(cloud), v.scan_problem(scan)):
        assert problem is None or (isinstance(problem, str) and problem)
    if v.cloud_problem(cloud) is None:
        assert c.cloud_points(cloud).shape == (cloud.height * cloud.width, 3)
