"""End to end (issue 20 item 5): the chair simulator's RS-Helios clouds and its odometry error
(a wheel 6 % larger than the bridge thinks: the odometry turns and runs short), the bridge
localising with KISS-ICP in its planner process. The estimated pose tracks the simulator's
true pose while the raw odometry drifts away from it."""

from __future__ import annotations

import json
import math
import time

from test_e2e import bridge_args, room_chair, wait_event

GOAL = (-0.2, -1.8, 0.0)  # 1.8 m straight ahead: the odometry's heading drifts ~0.2 rad


def _latest_status(bridge) -> dict:
    """The bridge's newest status line (older queued ones skipped)."""
    status = None
    while status is None or not bridge.lines.empty():
        obj = bridge.read_json(timeout=10)
        status = obj if obj.get("event") == "status" else status
    return status


def _pose_pairs(sim, bridge, until: float) -> list[tuple[list, list, list]]:
    """(true pose, estimated pose, odometry pose) every ~0.3 s until arrival or ``until``."""
    pairs = []
    while time.monotonic() < until:
        status = _latest_status(bridge)
        truth = sim.status()["pose"]
        pairs.append((truth, status["pose_map"], status["pose"]))
        if status["arrived"]:
            break
        time.sleep(0.3)
    return pairs


def test_estimated_pose_tracks_the_true_pose(start_sim, start_proc, room_map, artifact_dir,
                                             tmp_path):
    sim = room_chair(start_sim, room_map, tmp_path / "whill", "lidar.model=helios",
                     "wheel_radius_error=[0.06,0.0]")
    bridge = start_proc(bridge_args(
        sim, artifact_dir, tmp_path, f"scan_port={sim.scan_port}", "watchdog.overrun_periods=6",
        "watchdog.scan_stale_s=1.5",  # a loaded test host: clouds are ~0.7 MB each
        f"goal=[{GOAL[0]},{GOAL[1]},{GOAL[2]}]", "status_interval_s=0.2", "max_run_s=60"))
    wait_event(bridge, "first_command", timeout=60)
    pairs = _pose_pairs(sim, bridge, time.monotonic() + 40)
    time.sleep(0.5)  # stopped: the last status is the pose the chair stands at
    status = _latest_status(bridge)
    truth = sim.status()
    bridge.p.terminate()
    bridge.p.wait(timeout=30)
    stats = json.loads((tmp_path / "stats.json").read_text())

    assert status["arrived"] and not truth["collided"], bridge.stderr[-20:]
    est_err = math.dist(status["pose_map"][:2], truth["pose"][:2])
    odom_err = math.dist(status["pose"][:2], truth["pose"][:2])
    assert odom_err > 0.1, (odom_err, "the odometry error this test injects was not there")
    assert est_err < 0.05, (est_err, odom_err)
    # while driving (a status is up to 0.2 s old when read: ~0.1 m at the chair's speed)
    moving_err = [math.dist(e[:2], t[:2]) for t, e, _ in pairs]
    assert max(moving_err) < 0.15, moving_err
    loc = stats["localization"]
    assert loc["mode"] == "auto" and loc["frames"] >= 20 and loc["losses"] == 0, loc
    assert loc["frames_rejected"] <= 0.1 * loc["frames"], loc
