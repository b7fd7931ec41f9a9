"""Processes for the bridge tests: the chair simulator (and the bridge) as real subprocesses.

Every process started here is killed in teardown, whatever the test did.
"""

from __future__ import annotations

import fcntl
import json
import os
import queue
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


class Proc:
    """A subprocess with its stdout lines collected on a thread (JSON lines parsed)."""

    def __init__(self, args: list[str], env: dict | None = None, stdin=True) -> None:
        self.args = args
        self.p = subprocess.Popen(
            args, cwd=REPO, stdin=subprocess.PIPE if stdin else subprocess.DEVNULL,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, bufsize=1,
            env={**os.environ, **(env or {})}, start_new_session=True)
        self.lines: queue.Queue[str] = queue.Queue()
        self.stderr: list[str] = []
        threading.Thread(target=self._pump, daemon=True).start()
        threading.Thread(target=self._pump_err, daemon=True).start()

    def _pump(self) -> None:
        for line in self.p.stdout:
            self.lines.put(line.rstrip("\n"))

    def _pump_err(self) -> None:
        for line in self.p.stderr:
            self.stderr.append(line.rstrip("\n"))

    def readline(self, timeout: float = 60.0) -> str:
        try:
            return self.lines.get(timeout=timeout)
        except queue.Empty:
            raise AssertionError(f"no output from {self.args[:3]} within {timeout} s; stderr:\n"
                                 + "\n".join(self.stderr[-30:])) from None

    def read_json(self, event: str | None = None, timeout: float = 30.0) -> dict:
        deadline = time.monotonic() + timeout
        while True:
            line = self.readline(max(0.1, deadline - time.monotonic()))
            try:
                obj = json.loads(line)
            except json.JSONDecodeError:
                continue
            if event is None or obj.get("event") == event:
                return obj

    def send(self, line: str) -> None:
        self.p.stdin.write(line + "\n")
        self.p.stdin.flush()

    def kill(self) -> None:
        if self.p.poll() is None:
            try:
                os.killpg(self.p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        self.p.wait(timeout=10)


class ChairSim(Proc):
    def __init__(self, overrides: list[str]) -> None:
        super().__init__([sys.executable, "-m", "jaxwheel.bridge.chair_sim",
                          "--config", str(REPO / "configs/bridge/chair_sim.yaml"), *overrides],
                         env={"JAX_PLATFORMS": "cpu"})
        self.pty = self.readline(timeout=90)
        self.ready = self.read_json("ready", timeout=30)
        self.scan_port = self.ready["scan_port"]

    def status(self) -> dict:
        self.send("status")
        return self.read_json("status")


def _starting(make):
    """A fixture body: ``start(...)`` -> ``make(...)``, every process started killed at the end."""
    started: list[Proc] = []

    def start(*args, **kw):
        p = make(*args, **kw)
        started.append(p)
        return p

    yield start
    for p in started:
        p.kill()


@pytest.fixture
def start_sim():
    yield from _starting(lambda *overrides: ChairSim(list(overrides)))


@pytest.fixture
def start_proc():
    yield from _starting(Proc)


@pytest.fixture(scope="module")
def start_module_sim():
    """Simulators that live for a whole test module (killed at its end)."""
    yield from _starting(lambda *overrides: ChairSim(list(overrides)))


@pytest.fixture(scope="module")
def chair(start_module_sim, room_map, tmp_path_factory):
    """The shutdown and guardian tests' simulated chair, one per module (_stop_runs)."""
    from _stop_runs import simulated_chair

    return simulated_chair(start_module_sim, room_map, tmp_path_factory)


@pytest.fixture(scope="module")
def link_sim():
    """One simulator for a test module (the link tests share it)."""
    sim = ChairSim(["command_timeout_s=0.3", "lidar.n_beams=90"])
    yield sim
    sim.kill()


# A deliberately small controller so that export + compile stay short in tests.
TEST_CONTROLLER = ["horizon=15", "solver.n_samples=16", "solver.n_iters=5", "solver.n_refine=2"]
ROOM_CELLS = 120  # 6 m x 6 m at 0.05 m


@pytest.fixture(scope="session")
def room_map(tmp_path_factory) -> Path:
    """A 6 m x 6 m walled room with a box in it (the true world of the end-to-end tests)."""
    import numpy as np

    from jaxwheel.maps.grid import OccupancyGrid
    from jaxwheel.maps.io import save_map

    d = np.zeros((ROOM_CELLS, ROOM_CELLS), np.int8)
    d[:2, :] = d[-2:, :] = d[:, :2] = d[:, -2:] = 100
    d[36:48, 60:72] = 100  # a 0.6 m box at x 0..0.6, y -1.2..-0.6
    path = tmp_path_factory.mktemp("room") / "room.yaml"
    save_map(OccupancyGrid(d, 0.05, (-3.0, -3.0, 0.0)), path)
    return path


@pytest.fixture(scope="session")
def artifact_dir(tmp_path_factory, worker_id) -> Path:
    """Exported once per test run through the console script (jaxwheel-export), shared by the
    pytest-xdist workers: the first to need it exports it (~30 s) while the others wait."""
    base = tmp_path_factory.getbasetemp()
    shared = base if worker_id == "master" else base.parent
    out = shared / "artifact" / "art"
    with open(shared / "artifact.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        done = shared / "artifact.exported"
        if not done.exists():
            shutil.rmtree(out, ignore_errors=True)  # a worker's failed export, if any
            _export_test_artifact(out)
            done.touch()
    return out


def _export_test_artifact(out: Path) -> None:
    exe = Path(sys.executable).with_name("jaxwheel-export")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "jaxwheel.bridge.export"]
    overrides = "controller_overrides=[" + ",".join(TEST_CONTROLLER) + "]"
    res = subprocess.run(cmd + [f"out_dir={out}", f"sdf_shape=[{ROOM_CELLS},{ROOM_CELLS}]",
                                overrides], cwd=REPO, capture_output=True, text=True, timeout=600,
                         env={**os.environ, "JAX_PLATFORMS": "cpu"})
    assert res.returncode == 0, res.stderr[-3000:]
