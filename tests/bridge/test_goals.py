"""Goals in process: strict parsing, the controller reset on a new goal, status events and the
controller fault, the planner's moved / refused goals; a manifest missing a field (the CLI)."""

from __future__ import annotations

import hashlib
import json
import math
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest
from _fakes import make_bridge

from jaxwheel.bridge.inputs import GoalError, MapBounds, Plan, parse_goal
from jaxwheel.bridge.manifest import CHECKSUM, MANIFEST, ArtifactError, read_manifest
from jaxwheel.bridge.planner_worker import GoalCheck, GoalRefused, PlanReply

ROOM = MapBounds((-3.0, -3.0, 0.0), 6.0, 6.0)


@pytest.mark.parametrize("value, why", [
    ([True, False, 0], "x must be a number, got True"),
    ([1, 2, None], "yaw must be a number, got None"),
    (["1", 2, 0], "x must be a number, got '1'"),
    ([1e308, 1e308, 0], "(1e+308, 1e+308) is outside the map (x -3..3 m, y -3..3 m)"),
    ([math.inf, 0, 0], "x must be finite, got inf"),
    ([1.0, 2.0], "expected [x, y, yaw] or [x, y, qx, qy, qz, qw], got [1.0, 2.0]"),
    ({"x": 1}, "expected [x, y, yaw]"),
    ([0, 0, 0, 0, 0, 2], "must be a unit quaternion, norm 2"),
    ([0, 0, 0.7071, 0, 0, 0.7071], "must turn about z only"),
])
def test_bad_goals_are_refused_with_one_short_reason(value, why):
    with pytest.raises(GoalError) as info:
        parse_goal(value, ROOM)
    message = str(info.value)
    assert why in message and "\n" not in message and len(message) < 120


def test_goals_as_yaw_or_unit_quaternion():
    assert parse_goal([1, -2, 0.5], ROOM).tolist() == [1.0, -2.0, 0.5]
    q = [0.0, 0.0, math.sin(0.25), math.cos(0.25)]  # yaw 0.5
    np.testing.assert_allclose(parse_goal([1, -2, *q], ROOM), [1.0, -2.0, 0.5], atol=1e-12)
    assert parse_goal([0, 0, 3 * math.pi], ROOM)[2] == pytest.approx(math.pi)  # wrapped
    assert parse_goal([0, 0, -math.pi], ROOM)[2] == math.pi  # (-pi, pi], as every pose
    rotated = MapBounds((0.0, 0.0, math.pi / 2), 2.0, 1.0)  # x in [-1, 0], y in [0, 2]
    assert rotated.contains(-0.5, 1.5) and not rotated.contains(0.5, 1.5)


def test_a_bad_goal_is_one_log_line_and_leaves_the_goal(capsys):
    from jaxwheel.bridge.config import BridgeMapConfig

    bridge = make_bridge(map=BridgeMapConfig(width_m=6.0, height_m=6.0, origin=[-3.0, -3.0, 0.0]))
    assert bridge.set_goal([1.0, 1.0, 0.0])
    for bad in ([True, False, 0], [1e308, 1e308, 0]):
        assert not bridge.set_goal(bad)
    assert bridge.inputs.goal.seq == 1 and bridge.inputs.goal.pose.tolist() == [1.0, 1.0, 0.0]
    lines = [x for x in capsys.readouterr().err.splitlines() if "ignored goal" in x]
    assert len(lines) == 2 and all(len(x) < 160 for x in lines)
    assert [e["event"] for e in bridge.events] == ["goal", "goal_ignored", "goal_ignored"]


def test_config_goal_outside_the_map_is_a_config_error():
    from jaxwheel.bridge.config import BridgeConfig, load_config
    from jaxwheel.errors import ConfigError

    with pytest.raises(ConfigError, match=r"goal: \(9, 0\) is outside the map"):
        load_config(BridgeConfig, None, ["goal=[9.0,0.0,0.0]"])


class FakeController:
    """Statuses in turn; counts resets (the Supervisor's latch is what reset clears)."""

    def __init__(self, statuses):
        self.statuses = list(statuses)
        self.resets = 0
        self.goals = []

    def reset(self):
        self.resets += 1

    def set_plan(self, path):
        pass

    def compute(self, inp):
        self.goals.append(np.asarray(inp.goal).tolist())
        status = self.statuses.pop(0)
        message = "safe stop after 31 failed cycles: no progress" if status == "safe_stop" else ""
        return SimpleNamespace(status=status, message=message, command=np.zeros(2),
                               prediction=None)


def _drivable(bridge, statuses):
    bridge.controller = FakeController(statuses)
    bridge._control_input = lambda **kw: SimpleNamespace(**kw)
    bridge.link.send_velocity = lambda v, w: None
    bridge.record.commands_sent = 1  # past start-up
    return bridge.controller


def _tick(bridge, now):
    bridge.inputs.odometry = bridge.inputs.odometry._replace(time=now)
    goal = bridge.inputs.goal
    if goal.pose is not None and (bridge.inputs.plan is None or bridge.inputs.plan.seq != goal.seq):
        bridge.inputs.publish_plan(Plan(goal.seq, np.zeros((2, 3)), object()))
    bridge.control_tick(now)


def test_new_goal_resets_the_controller_and_clears_a_safe_stop():
    bridge = make_bridge()
    ctrl = _drivable(bridge, ["ok", "arrived", "ok", "ok", "safe_stop", "ok", "ok"])
    bridge.set_goal([1.0, 0.0, 0.0])
    for k in range(2):
        _tick(bridge, 100.0 + 0.05 * k)
    assert ctrl.resets == 1 and bridge.goals.reached == 1 and bridge.record.arrived
    bridge.set_goal([2.0, 0.0, 0.0])
    for k in range(4):  # ok, ok, safe_stop, then held without the controller
        _tick(bridge, 101.0 + 0.05 * k)
    assert ctrl.resets == 2 and not bridge.record.arrived
    assert "safe stop after 31 failed cycles" in bridge.fault()
    assert bridge.goals.status == "safe_stop" and len(ctrl.statuses) == 2
    assert bridge.link.sent[-1] == (0.0, 0.0)
    bridge.set_goal([2.0, 0.0, 0.0])  # the same goal again: a new goal all the same
    _tick(bridge, 102.0)
    assert ctrl.resets == 3 and bridge.fault() == ""
    kinds = [(e["event"], e.get("status")) for e in bridge.events]
    assert kinds == [("goal", None), ("controller_status", "ok"), ("controller_status", "arrived"),
                     ("goal", None), ("controller_status", "ok"),
                     ("controller_status", "safe_stop"), ("goal", None), ("fault_cleared", None),
                     ("controller_status", "ok")]


def test_a_moved_goal_is_an_event_and_the_controller_drives_to_it():
    bridge = make_bridge()
    ctrl = _drivable(bridge, ["ok", "ok"])
    bridge.set_goal([1.0, 0.0, 0.0])
    moved = np.array([1.0, 0.4, 0.0])
    reply = PlanReply(1, np.zeros((2, 3)), None, "", 1.0, moved, "the goal ... moved it", False)
    for k in range(2):  # a note is reported once per goal
        bridge._publish_reply(reply, object())
        _tick(bridge, 100.0 + 0.05 * k)
    assert ctrl.goals[-1] == moved.tolist()
    assert [e["event"] for e in bridge.events].count("goal_moved") == 1
    refused = PlanReply(2, None, None, "goal refused: x", 1.0, None, "x", True)
    bridge.set_goal([2.0, 0.0, 0.0])
    bridge._publish_reply(refused, object())
    assert bridge.events[-1]["event"] == "goal_refused" and bridge.record.plan_failures == 1


def test_goal_check_moves_or_refuses_a_goal_in_collision():
    from jaxwheel.maps.grid import OccupancyGrid
    from jaxwheel.planning.config import PlannerConfig
    from jaxwheel.robot import WheelchairParams

    data = np.zeros((120, 120), np.int8)
    data[:, 60:] = 100  # a wall filling x >= 0
    grid = OccupancyGrid(data, 0.05, (-3.0, -3.0, 0.0))
    robot = WheelchairParams()
    check = GoalCheck(robot, PlannerConfig(nearest_free_radius_m=1.0), 0.10)
    goal, note = check.resolve(grid, np.array([-2.0, 0.0, 0.0]))
    assert note == "" and goal.tolist() == [-2.0, 0.0, 0.0]
    goal, note = check.resolve(grid, np.array([-0.5, 0.0, 0.0]))  # its nose in the wall
    assert "is in collision" in note and "nearest_free moved it to" in note
    assert goal[0] < -0.5 and note.startswith("the goal ")
    with pytest.raises(GoalRefused, match="is in collision"):
        GoalCheck(robot, PlannerConfig(start_goal_policy="error"), 0.10).resolve(
            grid, np.array([-0.5, 0.0, 0.0]))


def _fake_artifact(tmp_path, **drop):
    out = tmp_path / "art"
    out.mkdir()
    files = {}
    for name in ("step.jaxexport", "pack.jaxexport"):
        (out / name).write_bytes(b"x")
        files[name] = hashlib.sha256(b"x").hexdigest()
    manifest = {"format": 2, "files": files, "control_rate_hz": 20.0, "sdf_shape": [120, 120],
                "controller": {}, "robot": {}}
    for key in drop:
        manifest.pop(key)
    data = json.dumps(manifest).encode()
    (out / MANIFEST).write_bytes(data)
    (out / CHECKSUM).write_text(hashlib.sha256(data).hexdigest())
    return out


def test_manifest_without_a_field_names_the_file_and_the_field(tmp_path):
    art = _fake_artifact(tmp_path, control_rate_hz=None)
    with pytest.raises(ArtifactError, match=r"manifest.json: field 'control_rate_hz' missing"):
        read_manifest(str(art))
    res = subprocess.run([sys.executable, "-m", "jaxwheel.bridge.runtime", "port=/dev/null",
                          f"artifact={art}"], capture_output=True, text=True, timeout=120,
                         cwd=tmp_path)
    assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr
    errors = [x for x in res.stderr.splitlines() if x.startswith("error:")]
    assert len(errors) == 1 and f"{art}/manifest.json" in errors[0]
    assert "'control_rate_hz' missing" in errors[0]
