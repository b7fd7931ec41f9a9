"""End to end through the simulated chair with the shipped bridge config: a sequence of goals
sent as UDP datagrams, one of them ending in a safe stop (the wheels stalled) and followed by a
new goal that is reached, bad goals ignored, a goal in an obstacle moved or refused, and then
the scans stopped (the shipped config watches them).

One simulator and one bridge for the whole sequence: each start-up costs seconds.
"""

from __future__ import annotations

import json
import math
import signal
import socket
import time

from test_e2e import PLANAR_180, bag_topics, bridge_args, drain, room_chair, wait_event

PERIOD = 0.05
SCAN_STALE_S = 1.0  # configs/bridge/bridge.yaml
# Straight ahead along y = -1.8 (past the box): short drives. Goal 2 ends in a safe stop, goal 3
# is the same pose sent again (before the fix a re-sent goal stayed in safe stop).
GOALS = [(-1.2, -1.8, 0.0), (0.0, -1.8, 0.0), (0.0, -1.8, 0.0), (1.5, -1.8, 0.0)]
IN_THE_BOX = (0.3, -0.9, 0.0)  # the room's box spans x 0..0.6, y -1.2..-0.6


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def send(port: int, message) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.sendto(message if isinstance(message, bytes) else json.dumps(message).encode(),
                 ("127.0.0.1", port))


def wait_for(proc, predicate, what, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        obj = proc.read_json(timeout=max(0.1, deadline - time.monotonic()))
        if predicate(obj):
            return obj
    raise AssertionError(f"no {what} within {timeout} s")


def arrived(bridge, seq, timeout=60):
    return wait_for(bridge, lambda o: o.get("event") == "arrived" and o.get("seq") == seq,
                    f"arrival at goal {seq}", timeout)


def test_goal_sequence_with_a_safe_stop_bad_goals_and_scans_stopped(
        start_sim, start_proc, room_map, artifact_dir, tmp_path):
    sim = room_chair(start_sim, room_map, tmp_path / "whill", *PLANAR_180)
    port = free_udp_port()
    # The shipped config (runtime's default --config): scans watched with its scan_stale_s.
    bridge = start_proc(bridge_args(sim, artifact_dir, tmp_path, f"scan_port={sim.scan_port}",
                                    f"goal_port={port}", "status_interval_s=0.5",
                                    f"bag_path={tmp_path / 'bag'}",
                                    "watchdog.overrun_periods=6"))  # (a loaded test machine)
    wait_event(bridge, "running", timeout=90)

    for bad in ([True, False, 0], [1e308, 1e308, 0], [0, 0, 0, 0, 0, 2]):
        send(port, {"goal": bad})
        ignored = wait_event(bridge, "goal_ignored", timeout=10)
        assert len(ignored["message"]) < 120
    send(port, b"not json")

    send(port, {"goal": list(GOALS[0])})
    first = arrived(bridge, 1)

    sim.send("stall 60")  # the wheels blocked: no progress, recovery runs out
    send(port, {"goal": list(GOALS[1])})
    wait_for(bridge, lambda o: o.get("event") == "controller_status"
             and o.get("status") == "safe_stop" and o.get("seq") == 2, "safe stop", 40)
    status = wait_event(bridge, "status", timeout=5)
    assert status["faulted"] and "safe stop" in status["fault"], status

    sim.send("stall 0")
    send(port, {"goal": list(GOALS[2])})  # the same pose again: a new goal all the same
    wait_event(bridge, "fault_cleared", timeout=10)
    third = arrived(bridge, 3)
    truth_3 = sim.status()["pose"]
    send(port, {"goal": list(GOALS[3])})
    fourth = arrived(bridge, 4)
    truth_4 = sim.status()["pose"]

    send(port, {"goal": list(IN_THE_BOX)})
    note = wait_for(bridge, lambda o: o.get("event") in ("goal_moved", "goal_refused")
                    and o.get("seq") == 5, "moved or refused goal", 20)
    assert "in collision" in note["message"]

    drain(bridge)
    sim.send("scans off")
    stop = wait_event(bridge, "stop", "scans", timeout=10)
    # Seen at the first tick after the bound: within one period of it, plus however late that
    # tick started (measured), plus 20 ms for the scan thread.
    assert stop["scan_age_ms"] - stop["tick_lateness_ms"] <= 1e3 * (SCAN_STALE_S + PERIOD) + 20

    bridge.p.send_signal(signal.SIGINT)
    bridge.p.wait(timeout=30)
    assert bridge.p.returncode == 0, "\n".join(bridge.stderr[-20:])
    stats = json.loads((tmp_path / "stats.json").read_text())
    # 1, 3 and 4 (goal 2 safe-stopped; a moved goal 5 may have been reached too)
    assert stats["goals_reached"] in (3, 4) if note["event"] == "goal_moved" else 3
    for reached, goal in ((first, GOALS[0]), (third, GOALS[2]), (fourth, GOALS[3])):
        assert math.dist(reached["pose"][:2], goal[:2]) < 0.1
    for truth, goal in ((truth_3, GOALS[2]), (truth_4, GOALS[3])):
        assert math.dist(truth[:2], goal[:2]) < 0.15
    assert "scans" in stats["stop_counts"] and not sim.status()["collided"]
    kinds = [e["event"] for e in stats["events"]]
    assert kinds.count("goal_ignored") == 3 and kinds.count("goal") == 5
    ignored_lines = [x for x in bridge.stderr if "ignored goal" in x]
    assert len(ignored_lines) == 3, ignored_lines  # one line each, never repeated
    # the events and stops in the bag too: at least the 3 + 5 goal events and the scans stop
    assert bag_topics(tmp_path / "bag").get("/rosout", 0) >= 3 + 5 + 1
