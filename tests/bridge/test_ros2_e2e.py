"""End to end over ROS 2 (issue 22): the bridge (``ros2.enabled=true``) drives the simulated
chair while a separate process that imports only cyclonedds (tests/bridge/ros2_peer.py: the ROS
2 types by their DDS names, no jaxwheel) is the rest of a ROS 2 system: it relays the chair's
LiDAR as LaserScan on /scan, sends PoseStamped goals on /goal_pose (bad ones, a second one
inside a 1 kHz flood) and receives /plan, /local_plan, /via_points, /map, /tf, /tf_static,
/odom and /diagnostics. Then a short second bridge run (``ros2.sensor=points``, the bridge
takes one sensor input) drives on the LiDAR relayed as PointCloud2 to one more goal.

One simulator and one peer for the sequence (each start-up costs seconds); a private DDS domain
so that parallel runs on the host do not see each other.
"""

from __future__ import annotations

import json
import math
import os
import signal
import sys
from pathlib import Path

from test_e2e import PLANAR_180, bridge_args, room_chair, wait_event
from test_goals_e2e import wait_for

PEER = Path(__file__).with_name("ros2_peer.py")
GOALS = [(-1.4, -1.8, 0.0), (-0.4, -1.8, 0.0)]  # along y = -1.8 (the room's box: x 0..0.6,
POINTS_GOAL = (0.4, -1.8, 0.0)                    # y -1.2..-0.6, passed beside)
GOAL_MIN_INTERVAL_S = 0.2  # ros2.goal_min_interval_s (configs/bridge/bridge.yaml)


def private_domain(salt: int = 0) -> int:
    return 120 + (os.getpid() * 7 + salt) % 100  # 120..219 (ROS's limit: 232)


def ros2_args(domain: int) -> list[str]:
    return ["ros2.enabled=true", f"ros2.domain_id={domain}", "ros2.interface=lo"]


def ask(peer, command: str, event: str = "done") -> dict:
    peer.send(command)
    return peer.read_json(event, timeout=20)


def bridge_on(sim, artifact_dir, tmp_path, domain, *extra):
    """A bridge over ROS 2 only: no scan_port, so its scans (and the scans watchdog's) come
    from /scan or /points."""
    return bridge_args(sim, artifact_dir, tmp_path, *ros2_args(domain),
                       "localization.mode=odometry", "status_interval_s=0.5",
                       "watchdog.overrun_periods=6", *extra)  # (a loaded test machine)


def stop(bridge, stats_path: Path) -> dict:
    bridge.p.send_signal(signal.SIGINT)
    bridge.p.wait(timeout=30)
    assert bridge.p.returncode == 0, "\n".join(bridge.stderr[-20:])
    return json.loads(stats_path.read_text())


def drive_on_points(sim, peer, start_proc, artifact_dir, tmp_path, domain):
    """A short second run on PointCloud2 (ros2.sensor=points): the peer relays the LiDAR as
    clouds, a bad cloud is ignored, one goal is reached from where the chair stands; the
    bridge finds the peer by unicast discovery (ros2.peers)."""
    ask(peer, "sensor points")
    x, y, yaw = sim.status()["pose"]
    stats_path = tmp_path / "stats_points.json"
    bridge = start_proc(bridge_on(sim, artifact_dir, tmp_path, domain, "ros2.sensor=points",
                                  "ros2.peers=[127.0.0.1]", f"initial_pose=[{x},{y},{yaw}]",
                                  f"stats_path={stats_path}"))
    wait_event(bridge, "running", timeout=90)
    ask(peer, "bad_cloud no_z")
    ask(peer, "goal {} {} {}".format(*POINTS_GOAL))
    reached = wait_for(bridge, lambda o: o.get("event") == "arrived", "arrival on clouds", 60)
    truth = sim.status()
    return reached, truth, stop(bridge, stats_path)


def test_goals_over_ros2_drive_the_chair_and_bad_inputs_are_ignored(
        start_sim, start_proc, room_map, artifact_dir, tmp_path):
    sim = room_chair(start_sim, room_map, tmp_path / "whill", *PLANAR_180)
    domain = private_domain()
    peer = start_proc([sys.executable, str(PEER), str(domain), str(sim.scan_port)])
    peer.read_json("ready", timeout=30)
    bridge = start_proc(bridge_on(sim, artifact_dir, tmp_path, domain))
    wait_event(bridge, "running", timeout=90)

    reasons = []
    for kind in ("nan", "zero_q", "frame"):  # one at a time: /goal_pose keeps the latest only
        ask(peer, f"bad_goal {kind}")
        reasons.append(wait_event(bridge, "goal_ignored", timeout=10)["message"])
    ask(peer, "bad_scan")
    assert any("not finite" in r for r in reasons) and any("zero quaternion" in r
                                                             for r in reasons)
    assert any("frame_id 'camera'" in r for r in reasons), reasons

    ask(peer, "goal {} {} {}".format(*GOALS[0]))
    first = wait_for(bridge, lambda o: o.get("event") == "arrived", "arrival at goal 1", 60)
    # The second goal ends a 1 kHz flood of random ones: the latest wins.
    flood = ask(peer, "flood 300 {} {} {}".format(*GOALS[1]))
    goal = wait_for(bridge, lambda o: o.get("event") == "goal" and o["goal"] == list(GOALS[1]),
                    "the flood's last goal", 20)
    second = wait_for(bridge, lambda o: o.get("event") == "arrived" and o["seq"] == goal["seq"],
                      "arrival at goal 2", 60)
    truth = sim.status()
    got = ask(peer, "summary", "summary")

    stats = stop(bridge, tmp_path / "stats.json")
    for reached, (x, y, _) in zip((first, second), GOALS, strict=True):
        assert math.dist(reached["pose"][:2], (x, y)) < 0.1
    assert math.dist(truth["pose"][:2], GOALS[1][:2]) < 0.15 and not truth["collided"]
    # At most one goal per goal_min_interval_s of the flood (as long as it took), and the last.
    assert goal["seq"] - first["seq"] <= 2 + math.ceil(flood["seconds"] / GOAL_MIN_INTERVAL_S)

    assert {"map->odom", "odom->base_link", "base_link->lidar"} <= set(got["frames"])
    last = got["last"]
    assert last["plan"]["frame"] == "map" and last["plan"]["n"] >= 2
    assert math.dist(last["plan"]["end"], GOALS[1][:2]) < 0.05
    assert last["local_plan"]["n"] > 1 and got["got"]["via_points"] > 0
    assert got["got"]["odom"] > 0 and math.dist(
        (last["base_link"]["x"], last["base_link"]["y"]), truth["pose"][:2]) < 0.2
    grid = last["map"]
    assert (grid["width"], grid["height"], grid["n"]) == (120, 120, 120 * 120)
    assert grid["occupied"] > 100 and grid["frame"] == "map"  # the room's walls, mapped
    loop = last["diagnostics"]["jaxwheel_bridge: control loop"]
    assert {"rate_hz", "jitter_p99_ms", "deadline_misses", "watchdog",
            "last_stop_reason"} <= set(loop)
    assert loop["watchdog"] == "ok" and float(loop["rate_hz"]) > 0
    inputs = last["diagnostics"]["jaxwheel_bridge: ros2 inputs"]
    assert "LaserScan has 10 ranges" in inputs["scan_last_ignored"], inputs
    assert inputs["goal_ignored"] == "3" and inputs["scan_ignored"] == "1"
    ros2 = stats["ros2"]
    assert ros2["goal"]["ignored"] == 3 and ros2["scan"]["received"] > 50
    assert stats["goals_reached"] == 2

    reached, truth, stats = drive_on_points(sim, peer, start_proc, artifact_dir, tmp_path, domain)
    assert math.dist(reached["pose"][:2], POINTS_GOAL[:2]) < 0.1
    assert math.dist(truth["pose"][:2], POINTS_GOAL[:2]) < 0.15 and not truth["collided"]
    points = stats["ros2"]["points"]
    assert points["received"] > 20 and points["ignored"] == 1, points
    assert "PointCloud2 has no field z" in points["last_ignored"], points
    assert stats["ros2"]["scan"]["received"] == 0 and stats["goals_reached"] == 1
