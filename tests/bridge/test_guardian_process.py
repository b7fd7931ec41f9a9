"""The guardian process on its own (no bridge, no JAX): a pty stands in for the chair's port,
the test holds the bridge's end of the pipe."""

from __future__ import annotations

import os
import select
import subprocess
import sys
import time
import tty

import pytest

from jaxwheel.bridge import protocol as P
from jaxwheel.bridge.guardian import Guardian, exiting, stop_frames


@pytest.fixture
def port():
    master, slave = os.openpty()
    tty.setraw(slave)
    yield master, os.ttyname(slave)
    os.close(master)
    os.close(slave)


def read_for(fd: int, seconds: float) -> bytes:
    out, deadline = b"", time.monotonic() + seconds
    while (left := deadline - time.monotonic()) > 0:
        if select.select([fd], [], [], left)[0]:
            out += os.read(fd, 4096)
    return out


def guardian(port_path: str, bridge_pid: int, timeout_s: float = 5.0):
    read_fd, write_fd = os.pipe()
    proc = subprocess.Popen(
        [sys.executable, "-m", "jaxwheel.bridge.guardian", "--fd", str(read_fd), "--port",
         port_path, "--timeout", str(timeout_s), "--retry", "1.0", "--bridge-pid",
         str(bridge_pid), "--dying-check", "0.1"], pass_fds=(read_fd,), stderr=subprocess.PIPE,
        text=True)
    os.close(read_fd)
    return proc, write_fd


def test_stop_frames_are_zero_release_stop_stream():
    frames = stop_frames()
    assert frames == (P.cmd_velocity(0, 0) + P.cmd_joystick(0, 0, P.USER_CONTROL_USER)
                      + P.cmd_stop_stream())


def test_eof_without_release_stops_the_chair(port):
    master, path = port
    proc, fd = guardian(path, os.getpid())
    os.write(fd, b"hhh")
    os.close(fd)  # the bridge is gone
    assert read_for(master, 3.0) == stop_frames()
    assert proc.wait(timeout=10) == 0


def test_clean_release_writes_nothing(port):
    master, path = port
    proc, fd = guardian(path, os.getpid())
    os.write(fd, b"hhdq")
    os.close(fd)
    assert proc.wait(timeout=10) == 0
    assert read_for(master, 0.3) == b""


def test_dying_bridge_noticed_before_its_pipe_closes(port):
    """A killed process's pipe closes only after its memory is torn down: a late heartbeat from
    a process that is gone already stops the chair (here the pipe never closes)."""
    master, path = port
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    assert exiting(dead.pid) and not exiting(os.getpid())
    proc, fd = guardian(path, dead.pid)
    os.write(fd, b"h")
    try:
        assert read_for(master, 2.0) == stop_frames()
        assert proc.wait(timeout=10) == 0
    finally:
        os.close(fd)


def test_hung_bridge_stopped_and_sent_sigterm(port):
    master, path = port
    hung = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    proc, fd = guardian(path, hung.pid, timeout_s=0.3)
    try:
        os.write(fd, b"h")
        assert read_for(master, 2.0) == stop_frames()
        assert hung.wait(timeout=10) == -15  # SIGTERM: the bridge's own stop path
    finally:
        hung.kill()
        os.close(fd)
    assert proc.wait(timeout=10) == 0


def test_bridge_side_never_blocks():
    g = Guardian("/nonexistent/port", 5.0, 0.0, 0.1)
    for _ in range(100_000):  # far more than a pipe holds: dropped, never blocking
        g.beat()
    g.released()
    g.close(wait_s=10)
    assert g.proc.returncode == 0 and not g.problem
