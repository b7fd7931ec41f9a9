"""The bad input issue 22 lists gets a reason; good input gets None."""

import math

import numpy as np
import pytest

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
