"""A simulated episode on ROS 2 (``sim.ros2.enabled``, issue 22): its topics reach a subscriber
in another participant, and a goal sent on /goal_pose after the last goal was reached becomes
the episode's next goal (a bad one is ignored and said so). A scripted goal-seeking controller
keeps the MPC's compilation out of the test; no pacing (rate_factor 0)."""

import math
import os
import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest
from test_episode import GRID, sim_config
from test_localization import cloud_at, drive, localize

from jaxwheel.control.interface import ControlOutput
from jaxwheel.errors import ConfigError
from jaxwheel.planning import PlannerConfig
from jaxwheel.robot import WheelchairParams
from jaxwheel.ros2 import messages as m
from jaxwheel.ros2.node import Ros2Node
from jaxwheel.ros2.topics import topic_spec
from jaxwheel.sim import ros2_session
from jaxwheel.sim.config import SimRos2Config
from jaxwheel.sim.episode import Navigator
from jaxwheel.sim.localization import se2_compose
from jaxwheel.sim.ros2_session import SimRos2Session

DOMAIN = 120 + (os.getpid() * 7 + 50) % 100  # private: parallel runs on the host do not meet
SECOND_GOAL = (4.0, 1.5, 0.0)


class GoalSeeking:
    """Turns towards the goal and drives at it (no MPC: nothing to compile)."""

    name = "goal_seeking"

    def reset(self):
        pass

    def set_plan(self, path):
        pass

    def compute(self, inp):
        dx, dy = np.asarray(inp.goal[:2]) - inp.pose[:2]
        err = math.atan2(dy, dx) - inp.pose[2]
        err = math.atan2(math.sin(err), math.cos(err))
        v = 0.0 if math.hypot(dx, dy) < 0.03 else min(0.4, math.hypot(dx, dy)) * max(
            0.0, math.cos(err))
        return ControlOutput(command=np.array([v, 1.5 * err if v > 0 else 0.0]),
                             prediction=np.array([inp.pose, inp.goal]),
                             via_points=np.array([inp.goal]))


class Peer:
    """RViz's side: counts what arrives; sends a bad goal, then a good one once the episode's
    own goals are done (its /diagnostics say "reached")."""

    def __init__(self) -> None:
        self.node = Ros2Node(DOMAIN, "lo")
        self.got: dict[str, int] = {}
        self.subs = {k: self.node.subscriber(topic_spec(k).name, topic_spec(k).type,
                                             topic_spec(k).reader_qos)
                     for k in ("clock", "tf", "tf_static", "plan", "local_plan", "map", "scan",
                               "cmd_vel", "odom", "diagnostics", "via_points")}
        spec = topic_spec("goal_pose")
        self.goals = self.node.publisher(spec.name, spec.type, spec.writer_qos)
        self.sent = False
        self.frames: set[str] = set()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.run, daemon=True)

    def goal(self, x, y, yaw):
        q = m.Quaternion(0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
        self.goals.publish(m.PoseStamped(m.Header(frame_id="map"),
                                         m.Pose(m.Point(x, y, 0.0), q)))

    def run(self):
        while not self.stop.wait(0.01):
            for key, sub in self.subs.items():
                for msg in sub.take():
                    self.got[key] = self.got.get(key, 0) + 1
                    if key == "tf":
                        self.frames |= {f"{tr.header.frame_id}->{tr.child_frame_id}"
                                        for tr in msg.transforms}
                    if key == "diagnostics" and not self.sent and any(
                            kv.value == "reached" for kv in msg.status[0].values):
                        self.goal(float("nan"), 1.5, 0.0)
                        time.sleep(0.3)  # (/goal_pose keeps the latest goal only)
                        self.goal(*SECOND_GOAL)
                        self.sent = True


def test_episode_topics_and_a_goal_from_ros2_becomes_the_next_goal(capsys):
    ros2 = SimRos2Config(enabled=True, domain_id=DOMAIN, interface="lo", rate_factor=0.0,
                         wait_for_goal_s=2.0, map_period_s=0.5)
    sim = sim_config(map_known=True, time_limit_s=40.0, ros2=ros2)
    nav = Navigator(WheelchairParams(), sim, PlannerConfig(), controller=GoalSeeking())
    peer = Peer()
    peer.thread.start()
    try:
        time.sleep(0.5)  # (discovery before the first period)
        rec = nav.run(GRID, [1.0, 1.5, 0.0], [[2.5, 1.5, 0.0]])
    finally:
        peer.stop.set()
        peer.thread.join(timeout=5)
        peer.node.close()
    s = rec.summary
    assert peer.sent and s.outcome == "reached" and s.goals_reached == 2, s.message
    assert rec.goals.shape == (2, 3) and np.allclose(rec.goals[1], SECOND_GOAL)
    assert math.dist(rec.pose_true[-1][:2], SECOND_GOAL[:2]) < 0.2
    assert any("ROS 2 goal ignored: goal position (nan" in e for _, e in rec.events)
    assert "ros2: ignored goal: goal position (nan" in capsys.readouterr().out
    assert np.all(np.diff(rec.t) > 0)  # the wait for the goal repeats no period
    for key in ("clock", "tf", "tf_static", "plan", "local_plan", "map", "scan", "cmd_vel",
                "odom", "via_points"):
        assert peer.got.get(key, 0) > 0, (key, peer.got)
    assert peer.frames == {"map->odom", "odom->base_link", "map->base_link_true"}


def test_tf_has_the_localisers_map_to_odom_correction():
    """sim.localization=lidar: /tf's map -> odom is KISS-ICP's correction and odom -> base_link
    the drifting wheel odometry, composed the estimate; without a localiser map -> odom is the
    identity."""
    poses = drive()[:8]
    loc, est, _ = localize(poses, [cloud_at(p, seed=k) for k, p in enumerate(poses)])
    session = object.__new__(SimRos2Session)
    session.nav = SimpleNamespace(localizer=loc)
    state = SimpleNamespace(pose_est=est[-1])
    map_to_odom, odom_pose = session._frames(state)
    assert np.abs(map_to_odom).max() > 1e-3  # the drift it corrected
    assert np.allclose(odom_pose, loc.odometry.pose)
    assert np.allclose(se2_compose(map_to_odom, odom_pose), est[-1], atol=1e-9)
    session.nav = SimpleNamespace(localizer=None)
    map_to_odom, odom_pose = session._frames(state)
    assert np.array_equal(map_to_odom, np.zeros(3)) and np.array_equal(odom_pose, est[-1])


def test_bad_sim_ros2_settings_name_the_field():
    for fields, name in (({"peers": ["192.168.1.20", "bad_name"]}, "peers"),
                         ({"truth_frame": "odom"}, "truth_frame"),
                         ({"domain_id": 233}, "domain_id")):
        with pytest.raises(ConfigError, match=f"ros2\\.{name}"):
            SimRos2Config(**fields)


def test_pacing_holds_real_time_and_a_late_start_is_no_burst(monkeypatch):
    """rate_factor 2 on a fake clock: periods ahead are slept to real time x 2; a loop 5 s
    behind (the first period's compilation) goes on paced from there, not unpaced until it
    caught up; /diagnostics' rate_factor is the achieved one over recent periods."""
    clock = [100.0]
    monkeypatch.setattr(ros2_session.time, "monotonic", lambda: clock[0])
    monkeypatch.setattr(ros2_session.time, "sleep", lambda s: clock.__setitem__(0, clock[0] + s))
    session = object.__new__(SimRos2Session)
    session.cfg = SimRos2Config(rate_factor=2.0)
    session.nav = SimpleNamespace(sim=SimpleNamespace(dt=0.1))
    session.wall0, session.recent = clock[0] - 5.0, ros2_session.deque(maxlen=50)
    walls = []
    for k in range(1, 21):
        clock[0] += 0.01  # the loop's own work: 10 ms a period
        session._pace(0.1 * k)
        walls.append(clock[0])
    assert walls[0] == pytest.approx(100.01)  # behind: no sleep, re-anchored
    assert np.allclose(np.diff(walls), 0.05)  # then 0.1 s of sim time per 0.05 s of wall
    assert session._achieved_rate() == pytest.approx(2.0)
