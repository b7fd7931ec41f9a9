"""End to end: the chair simulator and the bridge as two processes over a real pty.

One drive to a goal on a small map with faults injected on the way (odometry frozen, corrupt
frames, scans stopped, the pty closed and reopened), then the controller forced to overrun.
"""

from __future__ import annotations

import json
import math
import signal
import sys
import time

import pytest

GOAL = (1.8, -1.8, 0.0)
START = (-2.0, -1.8, 0.0)
PERIOD = 0.05


def bridge_args(sim, artifact_dir, tmp_path, *extra):
    return [sys.executable, "-m", "jaxwheel.bridge.runtime",
            f"port={sim.link}", f"artifact={artifact_dir}", "map.width_m=6", "map.height_m=6",
            "map.origin=[-3.0,-3.0,0.0]", f"initial_pose=[{START[0]},{START[1]},{START[2]}]",
            f"stats_path={tmp_path / 'stats.json'}", *extra]


def drain(proc):
    """Forget the events so far (organic stops on a loaded machine are not the injected ones)."""
    while not proc.lines.empty():
        proc.lines.get_nowait()


def wait_event(proc, event, kind=None, timeout=30.0):
    deadline = time.monotonic() + timeout
    while True:
        obj = proc.read_json(timeout=max(0.1, deadline - time.monotonic()))
        if obj.get("event") == event and (kind is None or obj.get("kind") == kind):
            return obj


def wait_sim(sim, predicate, timeout=20.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        st = sim.status()
        if predicate(st):
            return st
        time.sleep(0.1)
    raise AssertionError(f"simulator never reached the expected state; last {st}")


PLANAR_180 = ("lidar.n_beams=180", "lidar.range_max=6.0")  # the end-to-end tests' scanner


def room_chair(start_sim, room_map, link, *overrides):
    """The chair simulator in the room at START, its serial link at ``link`` (``sim.link``)."""
    sim = start_sim(f"map_yaml={room_map}", f"start_pose=[{START[0]},{START[1]},{START[2]}]",
                    f"link_path={link}", *overrides)
    sim.link = link
    return sim


@pytest.fixture
def sim_with_link(start_sim, room_map, tmp_path):
    return room_chair(start_sim, room_map, tmp_path / "whill", *PLANAR_180)


def test_drive_to_goal_through_faults(sim_with_link, start_proc, artifact_dir, tmp_path):
    sim = sim_with_link
    bag = tmp_path / "bag"
    bridge = start_proc(bridge_args(
        sim, artifact_dir, tmp_path, f"scan_port={sim.scan_port}", "watchdog.scan_stale_s=1.0",
        # Generous overrun limit: this shared test machine is loaded; overruns have their own test.
        "watchdog.overrun_periods=6", f"goal=[{GOAL[0]},{GOAL[1]},{GOAL[2]}]",
        "exit_on_arrival=true", "max_run_s=80", f"bag_path={bag}"))
    wait_event(bridge, "first_command", timeout=60)
    wait_sim(sim, lambda st: st["odometer"] > 0.2 and st["v"] > 0.05)

    # 1. Odometry frozen: the chair keeps running but sends no data set 1.
    drain(bridge)
    sim.send("freeze 0.6")
    stop = wait_event(bridge, "stop", "odometry", timeout=5)
    assert sim.status()["target"] == [0.0, 0.0]  # zero velocity was commanded
    wait_event(bridge, "resumed", timeout=10)

    # 2. Corrupt frames: bad checksums, truncations, wrong lengths, garbage.
    sim.send("garbage")
    sim.send("corrupt 0.3")
    time.sleep(1.0)
    sim.send("corrupt 0")

    # 3. Scans stopped.
    drain(bridge)
    sim.send("scans off")
    wait_event(bridge, "stop", "scans", timeout=10)
    sim.send("scans on")
    wait_event(bridge, "resumed", timeout=10)

    # 4. The pty closes (cable pulled) and comes back 1.5 s later under the same link path.
    drain(bridge)
    sim.send("disconnect 1.5")
    wait_event(bridge, "stop", "serial", timeout=10)
    wait_event(bridge, "resumed", timeout=20)

    arrived = wait_event(bridge, "arrived", timeout=60)
    bridge.p.wait(timeout=30)
    assert bridge.p.returncode == 0, "\n".join(bridge.stderr[-20:])
    stats = json.loads((tmp_path / "stats.json").read_text())
    truth = sim.status()
    assert stats["arrived"] and not truth["collided"]
    assert math.dist(truth["pose"][:2], GOAL[:2]) < 0.15
    assert math.dist(arrived["pose"][:2], truth["pose"][:2]) < 0.05  # odometry = truth
    assert {"odometry", "scans", "serial"} <= set(stats["stop_counts"])
    # Stale after 3 periods, seen at the first tick after that: at most one more period, plus
    # however late that tick itself started (measured), plus 10 ms for the reader thread.
    assert stop["odom_age_ms"] - stop["tick_lateness_ms"] < 1e3 * 4 * PERIOD + 10, stop
    assert stats["frames"]["corrupt_frames"] > 0 and stats["serial_opens"] >= 2
    assert truth["host_control"] is False  # released on exit
    topics = bag_topics(bag)
    assert {"/odom", "/scan", "/cmd_vel", "/plan", "/local_plan"} <= set(topics)
    assert all(topics[t] > 0 for t in ("/odom", "/scan", "/cmd_vel", "/plan"))


def bag_topics(path) -> dict:
    from rosbags.rosbag2 import Reader

    with Reader(path) as reader:
        return {c.topic: c.msgcount for c in reader.connections}


def test_overrun_stops_and_sigterm_releases(sim_with_link, start_proc, artifact_dir, tmp_path):
    sim = sim_with_link
    bridge = start_proc(bridge_args(
        sim, artifact_dir, tmp_path, "watchdog.scan_stale_s=0", "debug_controller_delay_s=0.08",
        f"goal=[{GOAL[0]},{GOAL[1]},{GOAL[2]}]"))
    stop = wait_event(bridge, "stop", "overrun", timeout=60)
    assert "controller overrun" in stop["reason"]
    time.sleep(0.5)
    bridge.p.send_signal(signal.SIGTERM)
    bridge.p.wait(timeout=20)
    assert bridge.p.returncode == 0
    stats = json.loads((tmp_path / "stats.json").read_text())
    truth = sim.status()
    assert stats["commands_sent"] == 0 and stats["stop_counts"]["overrun"] >= 1
    assert truth["odometer"] < 0.01 and truth["host_control"] is False
