"""SIGKILL of the bridge: its guardian process stops the chair and releases it to the joystick;
without a guardian the chair's own command timeout is the last line (it brakes but keeps host
control). The bag cut short opens with rosbags, and more of it after jaxwheel-bag-repair."""

from __future__ import annotations

import signal
import time

from _stop_runs import (
    bag_counts,
    driving_bridge,
    read_stats,
    tree,
    users_logs,
    wait_sim,
)

from jaxwheel.io.rosbag_split import repair_bag


def kill9(bridge) -> float:
    t_kill = time.monotonic()
    bridge.p.send_signal(signal.SIGKILL)  # the bridge alone (its guardian has its own session)
    bridge.p.wait(timeout=10)
    return t_kill


def test_sigkill_guardian_stops_and_releases(chair, start_proc, artifact_dir, tmp_path):
    folder, old_stats = users_logs(tmp_path)
    before = tree(tmp_path)
    bridge, logs = driving_bridge(chair, start_proc, artifact_dir, folder, old_stats)
    assert logs["guardian_pid"] > 0
    time.sleep(1.5)  # a finished split and a few stats flushes
    t_kill = kill9(bridge)
    truth = wait_sim(chair, lambda st: not st["host_control"], timeout=10)
    assert truth["target"] == [0.0, 0.0] and truth["released_at"] > t_kill
    print(f"SIGKILL -> zero + release at the chair: "
          f"{1e3 * (truth['released_at'] - t_kill):.1f} ms (guardian)")
    wait_sim(chair, lambda st: st["v"] == 0.0)
    assert read_stats(logs["stats"])["commands_sent"] > 0  # the last periodic flush
    cut = bag_counts(logs["bag"])  # opens as the kill left it
    repair_bag(logs["bag"], log=lambda msg: None)
    repaired = bag_counts(logs["bag"])
    assert repaired["/cmd_vel"] >= cut.get("/cmd_vel", 0) and repaired["/cmd_vel"] > 0
    assert {k: v for k, v in tree(tmp_path).items() if k in before} == before


def test_sigkill_without_guardian_chair_timeout_brakes(chair, start_proc, artifact_dir,
                                                       tmp_path):
    bridge, _ = driving_bridge(chair, start_proc, artifact_dir, tmp_path / "bag",
                               tmp_path / "stats.json", "guardian.enabled=false")
    # Killed while commanded to move: the chair's timeout counts only against a moving target
    # (a bridge braking for a cycle under load, v still > 0, made this test time out).
    moving = wait_sim(chair, lambda st: st["target"] != [0.0, 0.0] and st["v"] > 0.05)
    t_kill = kill9(bridge)
    timeouts = moving["command_timeouts"]
    truth = wait_sim(chair, lambda st: st["command_timeouts"] > timeouts and st["v"] == 0.0)
    assert truth["timeout_at"] > t_kill and truth["target"] == [0.0, 0.0]
    assert truth["host_control"] is True  # the timeout brakes; only a release gives it back
    print(f"SIGKILL, no guardian -> chair timeout at {1e3 * (truth['timeout_at'] - t_kill):.1f} ms")
