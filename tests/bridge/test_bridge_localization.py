"""The bridge's localisation (issue 20 item 5), in process: its config mirrors the simulator's
LocalizerConfig, the planner process's localiser corrects a drifting odometry and reports a
loss, and the control thread composes the correction and holds still while localisation is lost.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from _fakes import make_bridge

from jaxwheel.bridge.config import (
    BridgeConfig,
    BridgeLocalizationConfig,
    ChairSimConfig,
    load_config,
)
from jaxwheel.bridge.inputs import Correction, Goal
from jaxwheel.bridge.planner_worker import LocalizeFrame, _Localization
from jaxwheel.bridge.scan_link import CloudMessage
from jaxwheel.errors import ConfigError

HALF = 3.0  # a 6 m square room with a 1 m pillar at (1.5, 1.0): walls on every side
ANGLES = np.linspace(-math.pi, math.pi, 360, endpoint=False)


def test_config_mirrors_the_simulators_localizer():
    from jaxwheel.sim.localization import LocalizerConfig

    ours, sim = BridgeLocalizationConfig(), LocalizerConfig()
    fields = ours.localizer_fields()
    assert set(fields) == set(LocalizerConfig.__dataclass_fields__) - {"odometry"}
    assert all(fields[k] == getattr(sim, k) for k in fields), fields
    assert LocalizerConfig(**fields) == sim
    with pytest.raises(ConfigError, match="localization.max_jump_m"):
        load_config(BridgeConfig, None, ["localization.max_jump_m=-1"])
    with pytest.raises(ConfigError, match="localization.mode"):
        load_config(BridgeConfig, None, ["localization.mode=gps"])
    assert ours.localizes(cloud=True) and not ours.localizes(cloud=False)
    with pytest.raises(ConfigError, match="wheel_radius_error"):  # the chair simulator's
        ChairSimConfig(wheel_radius_error=[0.6, 0.0])


def _ranges(sensor: np.ndarray) -> np.ndarray:
    """Exact planar ranges in the room (walls and the pillar's box) from a sensor pose."""
    a = sensor[2] + ANGLES
    c, s = np.cos(a), np.sin(a)
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(c > 0, (HALF - sensor[0]) / c, (-HALF - sensor[0]) / c)
        ty = np.where(s > 0, (HALF - sensor[1]) / s, (-HALF - sensor[1]) / s)
        out = np.minimum(np.abs(tx), np.abs(ty))
        for lo, hi in (((1.0, 0.5), (2.0, 1.5)),):  # slab test against the pillar
            t0 = np.maximum.reduce([np.minimum((lo[0] - sensor[0]) / c, (hi[0] - sensor[0]) / c),
                                    np.minimum((lo[1] - sensor[1]) / s, (hi[1] - sensor[1]) / s)])
            t1 = np.minimum.reduce([np.maximum((lo[0] - sensor[0]) / c, (hi[0] - sensor[0]) / c),
                                    np.maximum((lo[1] - sensor[1]) / s, (hi[1] - sensor[1]) / s)])
            out = np.where((t1 >= t0) & (t0 > 0), np.minimum(out, t0), out)
    return out


def _frame(robot, t: float, true: np.ndarray, odom: np.ndarray):
    from jaxwheel.sim.localization import se2_compose

    mount = CloudMessage(0, 0.0, 0, (robot.lidar_x, robot.lidar_y, robot.lidar_z,
                                     robot.lidar_yaw), None).lidar_to_base()
    sensor = se2_compose(true, np.array([robot.lidar_x, robot.lidar_y, robot.lidar_yaw]))
    return LocalizeFrame(None, mount, t, odom), _ranges(sensor)


def test_the_localiser_corrects_odometry_drift_and_reports_a_loss():
    from jaxwheel.bridge.config import BridgeLocalizationConfig as Cfg
    from jaxwheel.robot import WheelchairParams
    from jaxwheel.sim.localization import se2_compose

    robot = WheelchairParams()
    loc = _Localization(Cfg().localizer_fields(), robot)
    true, odom = np.array([-1.5, -1.0, 0.0]), np.array([-1.5, -1.0, 0.0])
    for k in range(40):  # 10 Hz, 0.05 m a frame; odometry turns 0.004 rad too many a frame
        step = np.array([0.05, 0.0, 0.02])
        true = se2_compose(true, step)
        odom = se2_compose(odom, step + np.array([0.0, 0.0, 0.004]))
        frame, ranges = _frame(robot, 0.1 * k, true, odom)
        loc.correct(frame, ranges, ANGLES, 0.1, 20.0)
    estimate = loc.to_map(odom)
    assert math.dist(odom[:2], true[:2]) > 0.1  # the drift this test injects
    assert math.dist(estimate[:2], true[:2]) < 0.02 and abs(estimate[2] - true[2]) < 0.01
    report = loc.report()
    assert report.frames == 40 and report.rejected == 0 and not report.lost
    assert len(report.ms) == 40 and loc.report().ms == ()  # each report: the times since the last

    empty = np.full_like(ANGLES, 20.0)  # no return at all: every frame rejected
    for k in range(25):
        frame, _ = _frame(robot, 4.0 + 0.1 * k, true, odom)
        loc.correct(frame, empty, ANGLES, 0.1, 20.0)
    report = loc.report()
    assert report.lost.startswith("localization lost") and report.rejected == 25
    assert any("rejected" in e for e in report.events), report.events
    frame, ranges = _frame(robot, 6.6, true, odom)
    loc.correct(frame, ranges, ANGLES, 0.1, 20.0)  # registering again
    report = loc.report()
    assert not report.lost and any("registering again" in e for e in report.events)


def test_control_thread_composes_the_correction_and_stops_when_lost():
    from jaxwheel.sim.localization import se2_compose

    bridge = make_bridge()
    odometry = bridge.inputs.odometry._replace(pose=np.array([1.0, 2.0, 0.5]))
    assert np.allclose(bridge._in_map(odometry).pose, odometry.pose)  # no correction: odom
    correction = np.array([0.3, -0.2, 0.1])
    bridge.inputs.publish_correction(correction, "", 1.0)
    assert np.allclose(bridge._in_map(odometry).pose, se2_compose(correction, odometry.pose))
    assert bridge._frame() == "map"

    lost = "localization lost: KISS-ICP rejected every frame for 2.0 s (last: 0 points)"
    bridge.inputs.publish_correction(correction, lost, 2.0)
    goal = Goal(np.array([3.0, 0.0, 0.0]), 1)
    bridge._check_localization(goal)
    assert bridge.goals.fault == lost and lost in bridge.fault()
    assert bridge.events[-1]["event"] == "localization_stop"
    bridge.inputs.publish_correction(correction, "", 3.0)  # registering again
    bridge._check_localization(goal)
    assert bridge.goals.fault == lost  # held until a new goal, as a safe stop
    bridge._start_goal(Goal(goal.pose, 2))
    bridge._check_localization(Goal(goal.pose, 2))
    assert bridge.goals.fault == "" and not bridge.fault()


def test_correction_is_rep105():
    c = Correction(np.array([1.0, 0.0, math.pi / 2]), "", 0.0)
    assert np.allclose(c.map_pose(np.array([1.0, 0.0, 0.0])), [1.0, 1.0, math.pi / 2])
