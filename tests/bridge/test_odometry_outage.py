"""Odometry across a serial outage: the chair's motor angles keep counting, so the travel during
an outage is integrated when it is known to be below half a wheel turn, else the pose is flagged
uncertain (a ``pose`` stop) until a pose fix."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _fakes import make_bridge

from jaxwheel.bridge.odometry import (
    WheelOdometry,
    outage_travel_bound,
    unambiguous_travel,
    wheel_speeds,
)

R, B = 0.1325, 0.496


def _angles(travel_right: float, travel_left: float) -> tuple[float, float]:
    """Wrapped motor angles after these wheel travels from angle 0 (right decreases forward)."""
    wrap = lambda a: math.atan2(math.sin(a), math.cos(a))  # noqa: E731
    return wrap(-travel_right / R), wrap(travel_left / R)


def test_travel_during_an_outage_is_integrated_when_it_is_unambiguous():
    odo = WheelOdometry(R, B, max_wheel_speed=2.5, min_interval=0.02)
    odo.update(0.0, 0.0, now=0.0)
    # 5 s without samples; the chair rolled on 0.3 m (less than half a wheel turn, 0.416 m)
    pose = odo.update(*_angles(0.3, 0.3), now=5.0)
    np.testing.assert_allclose(pose, [0.3, 0.0, 0.0], atol=1e-9)
    assert 0.3 < unambiguous_travel(R) == pytest.approx(math.pi * R)


def test_outage_bound_from_the_chairs_timeout_and_braking():
    # 0.4 m/s (the controller's v_max): 0.12 m on the last command + 0.04 m braking
    assert outage_travel_bound((0.4, -0.4, 0.0), 0.3, 2.0) == pytest.approx(0.16)
    assert wheel_speeds(0.4, 1.0, B) == pytest.approx((0.648, 0.152))
    assert outage_travel_bound((1.6,), 0.3, 2.0) > unambiguous_travel(R)


class _Link:
    connected, opens, last_command = True, 2, (0.0, 0.0)

    def send_stop(self):
        self.stops = getattr(self, "stops", 0) + 1


def test_bridge_keeps_the_reference_or_flags_the_pose_uncertain():
    bridge = make_bridge()
    bridge.link = _Link()
    bridge.odo.update(0.0, 0.0, now=0.0)
    bridge.odo.velocity = np.array([0.4, 0.0])
    bridge._bridge_outage()
    assert bridge.odo._prev is not None and bridge.pose_uncertain == ""
    assert bridge.events[-1]["event"] == "odometry_bridged"

    bridge.link.last_command = (1.6, 0.0)  # fast enough to turn a wheel half a revolution
    bridge._bridge_outage()
    assert bridge.odo._prev is None and "travel unknown" in bridge.pose_uncertain
    assert bridge.events[-1]["event"] == "pose_uncertain"
    bridge.record.commands_sent = 1
    bridge.inputs.odometry = bridge.inputs.odometry._replace(time=10.0)
    bridge.control_tick(10.0)
    assert bridge.watchdog.stops[-1].kind == "pose" and bridge.link.stops == 1
    assert "pose uncertain" in bridge.fault()

    assert not bridge.relocalise([True, 0, 0])  # strict like a goal
    assert bridge.relocalise([1.0, 2.0, 0.5]) and bridge.pose_uncertain == ""
    pose = bridge.odo.update(0.0, 0.0, now=11.0)  # the fix applies at the next sample
    assert pose.tolist() == [1.0, 2.0, 0.5]
