"""Shared by the shutdown and guardian tests: one simulated chair per module, a bridge driving it
towards a far goal, and the logs a user already had (which must survive every run). The
``chair`` fixture (tests/bridge/conftest.py) is :func:`simulated_chair`."""

from __future__ import annotations

import hashlib
import json
import sys
import time
from pathlib import Path

from rosbags.rosbag2 import Reader

GOAL = (1.8, -1.8, 0.0)
START = (-2.0, -1.8, 0.0)


def simulated_chair(start_module_sim, room_map, tmp_path_factory):
    """One simulated chair for a test module (each test leaves it stopped): each module's
    ``chair`` fixture."""
    link = tmp_path_factory.mktemp("chair") / "whill"
    sim = start_module_sim(f"map_yaml={room_map}", f"start_pose=[{START[0]},{START[1]},{START[2]}]",
                           f"link_path={link}", "lidar.n_beams=90", "lidar.range_max=6.0")
    sim.link = link
    return sim


def tree(root: Path) -> dict[str, str]:
    """Every file under ``root`` -> sha256."""
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def users_logs(root: Path) -> tuple[Path, Path]:
    """A folder holding notes.txt and a previous bag, and a previous stats file, as a user
    would have them; returns (bag folder, stats file)."""
    from jaxwheel.io.rosbag import BagWriter

    folder = root / "logs"
    folder.mkdir()
    (folder / "notes.txt").write_text("chair 3, left wheel squeaks\n")
    with BagWriter(folder / "run1_bag") as bag:
        bag.write_cmd_vel(0.0, 0.1, 0.0)
    stats = root / "stats.json"
    stats.write_text('{"previous": true}\n')
    return folder, stats


def bridge_args(sim, artifact_dir, bag: Path, stats: Path, *extra: str) -> list[str]:
    pose = sim.status()["pose"]  # the chair moved in earlier tests: odometry starts there
    return [sys.executable, "-m", "jaxwheel.bridge.runtime",
            f"port={sim.link}", f"artifact={artifact_dir}", "map.width_m=6", "map.height_m=6",
            "map.origin=[-3.0,-3.0,0.0]", f"initial_pose=[{pose[0]},{pose[1]},{pose[2]}]",
            f"goal=[{GOAL[0]},{GOAL[1]},{GOAL[2]}]", f"scan_port={sim.scan_port}",
            "watchdog.scan_stale_s=1.0", "watchdog.overrun_periods=6", "max_run_s=120",
            "bag_split_s=1.0", "bag_flush_s=0.2", "stats_flush_s=0.5",
            f"bag_path={bag}", f"stats_path={stats}", *extra]


def wait_event(proc, event, timeout=60.0) -> dict:
    deadline = time.monotonic() + timeout
    while True:
        obj = proc.read_json(timeout=max(0.1, deadline - time.monotonic()))
        if obj.get("event") == event:
            return obj


def wait_sim(sim, predicate, timeout=20.0) -> dict:
    deadline = time.monotonic() + timeout
    st = sim.status()
    while not predicate(st):
        if time.monotonic() > deadline:
            raise AssertionError(f"simulator never reached the expected state; last {st}")
        time.sleep(0.05)
        st = sim.status()
    return st


def driving_bridge(sim, start_proc, artifact_dir, bag, stats, *extra):
    """A bridge started and driving the chair; returns (process, its logs event)."""
    bridge = start_proc(bridge_args(sim, artifact_dir, bag, stats, *extra))
    logs = wait_event(bridge, "logs")
    wait_event(bridge, "first_command")
    wait_sim(sim, lambda st: st["host_control"] and st["v"] > 0.05)
    return bridge, logs


def bag_counts(path) -> dict[str, int]:
    with Reader(path) as reader:
        return {c.topic: c.msgcount for c in reader.connections}


def read_stats(path) -> dict:
    return json.loads(Path(path).read_text())
