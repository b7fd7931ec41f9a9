"""Every stop signal ends in a stopped, released chair with the logs written, and no log a user
had is ever touched: end to end through the simulated chair (one chair for the module)."""

from __future__ import annotations

import os
import pty
import select
import signal
import socket
import subprocess
import time

import pytest
from _stop_runs import (
    bag_counts,
    bridge_args,
    driving_bridge,
    read_stats,
    tree,
    users_logs,
    wait_sim,
)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT],
                         ids=lambda sig: sig.name)
def test_signal_stops_releases_and_keeps_logs(sig, chair, start_proc, artifact_dir, tmp_path):
    folder, old_stats = users_logs(tmp_path)
    before = tree(tmp_path)
    bridge, logs = driving_bridge(chair, start_proc, artifact_dir, folder, old_stats)
    assert logs["bag"] == f"{folder}_1" and logs["stats"] == str(tmp_path / "stats_1.json")
    t_signal = time.monotonic()
    bridge.p.send_signal(sig)
    bridge.p.wait(timeout=30)
    assert bridge.p.returncode == 0, "\n".join(bridge.stderr[-20:])
    truth = chair.status()
    assert truth["host_control"] is False and truth["target"] == [0.0, 0.0]
    assert truth["released_at"] >= t_signal  # (the zero may have come just before: a stop)
    print(f"{sig.name} -> zero + release at the chair: "
          f"{1e3 * (truth['released_at'] - t_signal):.1f} ms")
    stats = read_stats(logs["stats"])
    assert stats["stop_reason"] == f"signal {sig.name}" and stats["commands_sent"] > 0
    counts = bag_counts(logs["bag"])
    assert counts["/cmd_vel"] > 0 and counts["/odom"] > 0
    assert {k: v for k, v in tree(tmp_path).items() if k in before} == before  # untouched


def test_failing_startup_touches_nothing(chair, artifact_dir, tmp_path):
    folder, old_stats = users_logs(tmp_path)
    before = tree(tmp_path)
    names = sorted(p.name for p in tmp_path.rglob("*"))
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(("127.0.0.1", 0))
        port = busy.getsockname()[1]
        res = subprocess.run(bridge_args(chair, artifact_dir, folder, old_stats,
                                         f"goal_port={port}"),
                             capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert res.returncode == 2, res.stderr[-2000:]
    assert f"error: goal_port {port}" in res.stderr and "Traceback" not in res.stderr
    assert tree(tmp_path) == before and sorted(p.name for p in tmp_path.rglob("*")) == names
    assert chair.status()["host_control"] is False  # never commanded



def test_terminal_hangup_stops_releases_and_writes_logs(chair, artifact_dir, tmp_path):
    """The bridge on a terminal that goes away (a dropped SSH session): SIGHUP from the kernel,
    and every later write to the terminal fails (EIO); the stop path still runs to its end."""
    args = bridge_args(chair, artifact_dir, tmp_path / "bag", tmp_path / "stats.json")
    pid, master = pty.fork()
    if pid == 0:  # the child: the bridge, its terminal the pty
        os.execv(args[0], args)
    out = b""
    try:
        deadline = time.monotonic() + 120
        while b"first_command" not in out and time.monotonic() < deadline:
            if select.select([master], [], [], 1.0)[0]:
                out += os.read(master, 65536)
        wait_sim(chair, lambda st: st["host_control"] and st["v"] > 0.05)
        t_hangup = time.monotonic()
    finally:
        os.close(master)  # hang up
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0, out.decode(errors="replace")[-2000:]
    truth = chair.status()
    assert truth["host_control"] is False and truth["released_at"] >= t_hangup
    stats = read_stats(tmp_path / "stats.json")
    assert stats["stop_reason"] == "signal SIGHUP" and stats["commands_sent"] > 0
    assert bag_counts(tmp_path / "bag")["/cmd_vel"] > 0
