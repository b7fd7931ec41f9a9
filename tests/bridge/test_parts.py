"""The bridge's small parts: no import-time side effects, the start-up priority, the shared
inputs, the goal-setting seam and the slow-cycle record."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import textwrap
import threading

import numpy as np
import pytest
from _fakes import make_bridge

from jaxwheel.bridge.diagnostics import CycleDiagnostics
from jaxwheel.bridge.inputs import Plan, SharedInputs


def _in_new_session(code: str) -> dict:
    """Run ``code`` (which prints one JSON line) in a fresh interpreter in its own session, so
    that its autogroup is its own: whatever it changes cannot touch the test session."""
    res = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True,
                         text=True, timeout=120, start_new_session=True,
                         env={**os.environ, "JAX_PLATFORMS": "cpu"})
    assert res.returncode == 0, res.stderr[-2000:]
    return json.loads(res.stdout.strip().splitlines()[-1])


# Calls allowed in a module's top-level code: they only build values.
PURE_CALLS = {"os.path.join", "os.path.dirname", "os.path.abspath", "struct.Struct",
              "threading.Lock", "threading.RLock", "dataclass"}


def test_no_bridge_module_does_anything_at_import():
    """Top-level code of every jaxwheel.bridge module: imports, definitions, constants built by
    PURE_CALLS, and a ``__main__`` guard that only calls main(). (Before, runtime.py read and
    raised the process's priority at import.)"""
    import ast
    from pathlib import Path

    import jaxwheel.bridge as pkg

    found = []
    for path in sorted(Path(pkg.__path__[0]).glob("*.py")):
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, ast.If) and ast.unparse(node.test) == "__name__ == '__main__'":
                ok = [ast.unparse(n) for n in node.body] == ["sys.exit(main())"]
            elif isinstance(node, (ast.Import, ast.ImportFrom)):
                ok = True
            elif isinstance(node, (ast.FunctionDef, ast.ClassDef)):  # run at import: decorators
                ok = {ast.unparse(d.func) for d in node.decorator_list
                      if isinstance(d, ast.Call)} <= PURE_CALLS
            else:
                calls = {ast.unparse(c.func) for c in ast.walk(node) if isinstance(c, ast.Call)}
                ok = isinstance(node, (ast.Assign, ast.AnnAssign, ast.Expr)) and calls <= PURE_CALLS
            if not ok:
                found.append(f"{path.name}:{node.lineno}: {ast.unparse(node)[:80]}")
    assert found == []


def test_importing_any_bridge_module_changes_no_priority_and_starts_no_thread():
    """Before: importing jaxwheel.bridge.runtime as __main__ reniced the process. Every module
    of jaxwheel.bridge is imported here (runtime both ways) and the nice values, the session's
    autogroup nice and the thread count must be what they were."""
    got = _in_new_session("""
        import importlib, json, os, pkgutil, runpy, threading
        from jaxwheel.bridge import priorities

        def state():
            return [os.getpriority(os.PRIO_PROCESS, 0), priorities.read_autogroup_nice(),
                    threading.active_count()]

        before = state()
        import jaxwheel.bridge as pkg
        names = [m.name for m in pkgutil.iter_modules(pkg.__path__, "jaxwheel.bridge.")]
        for name in names:
            importlib.import_module(name)
        runpy.run_module("jaxwheel.bridge.runtime", run_name="not_main")
        print(json.dumps({"before": before, "after": state(), "modules": names}))
    """)
    assert "jaxwheel.bridge.runtime" in got["modules"] and len(got["modules"]) >= 12
    assert got["after"] == got["before"]


def test_startup_priority_is_raised_and_restored_for_every_thread():
    got = _in_new_session("""
        import json, os, threading
        from jaxwheel.bridge import priorities

        start = priorities.StartupPriority()
        before = (os.getpriority(os.PRIO_PROCESS, 0), priorities.read_autogroup_nice())
        start.raise_to(before[0] + 5)  # lower priority: needs no privilege
        seen, done = {}, threading.Event()

        def child():  # started while raised: inherits the start-up nice
            seen["tid"] = threading.get_native_id()
            seen["nice"] = os.getpriority(os.PRIO_PROCESS, 0)
            done.wait(10)

        t = threading.Thread(target=child)
        t.start()
        while "nice" not in seen:
            pass
        raised = (seen["nice"], priorities.read_autogroup_nice())
        try:
            start.restore()
            restored = os.getpriority(os.PRIO_PROCESS, seen["tid"])
        finally:
            done.set()
            t.join()
        print(json.dumps({"before": before, "raised": raised, "restored": restored,
                          "group": priorities.read_autogroup_nice(),
                          "permitted": os.geteuid() == 0}))
    """)
    nice0, group0 = got["before"]
    assert got["raised"][0] == nice0 + 5
    if group0 is not None:
        assert got["raised"][1] == nice0 + 5
    if not got["permitted"]:
        pytest.skip("raising the priority back needs CAP_SYS_NICE")
    assert got["restored"] == nice0 and got["group"] == group0


def test_goal_changes_are_numbered_once_each_from_many_threads():
    inputs = SharedInputs((0.0, 0.0, 0.0))
    assert inputs.goal.pose is None and inputs.goal.seq == 0
    switch = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # interleave the writers as much as possible
    try:
        threads = [threading.Thread(target=lambda: [inputs.set_goal(np.zeros(3))
                                                    for _ in range(2000)]) for _ in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(switch)
    assert inputs.goal.seq == 8000 and inputs.wake_planner.is_set()


def test_a_plan_is_driven_only_for_the_goal_it_was_made_for():
    inputs = SharedInputs((0.0, 0.0, 0.0), goal=[1.0, 0.0, 0.0])
    path = np.zeros((4, 3))
    assert inputs.path_for(inputs.goal) is None  # no plan yet
    inputs.publish_plan(Plan(inputs.goal.seq, path, None))
    assert inputs.path_for(inputs.goal).path is path
    inputs.publish_plan(Plan(inputs.goal.seq, None, None))  # the planner failed
    assert inputs.path_for(inputs.goal) is None
    inputs.publish_plan(Plan(inputs.goal.seq, path, None))
    goal = inputs.set_goal(np.array([2.0, 0.0, 0.0]))  # the old plan leads elsewhere
    assert goal.seq == 1 and inputs.path_for(goal) is None


def test_scans_carry_the_pose_at_their_arrival():
    inputs = SharedInputs((0.0, 0.0, 0.0))
    assert inputs.add_scan("scan 1", 1.0) is True
    assert inputs.publish_odometry(np.array([1.0, 2.0, 0.5]), np.zeros(2), 1.5) is True
    assert inputs.add_scan("scan 2", 2.0) is False
    taken = inputs.take_scans()
    assert [m for m, *_ in taken] == ["scan 1", "scan 2"] and inputs.take_scans() == []
    assert [t for *_, t in taken] == [1.0, 2.0]  # arrival times (the localiser's clock)
    assert taken[0][1].tolist() == [0.0, 0.0, 0.0] and taken[1][1].tolist() == [1.0, 2.0, 0.5]
    assert inputs.scan_time == 2.0 and inputs.odometry.time == 1.5


def test_bridge_set_goal_numbers_the_goal_and_ignores_non_finite(capsys):
    bridge = make_bridge()
    assert bridge.set_goal([1.0, 2.0, 0.0])
    assert bridge.inputs.goal.seq == 1 and bridge.inputs.goal.pose.tolist() == [1.0, 2.0, 0.0]
    assert bridge.inputs.wake_planner.is_set()
    assert not bridge.set_goal([math.nan, 0.0, 0.0])
    assert bridge.inputs.goal.seq == 1
    assert "ignored goal: x must be finite" in capsys.readouterr().err


def test_slow_cycle_record_fields():
    cycle = CycleDiagnostics()
    cycle.begin(10.5, 10.49, (1.0, 3, 0), 0.25, 2)
    cycle.controller_start, cycle.controller_end = 10.501, 10.507
    cycle.sent = 10.5075
    cycle.new_sdf = True
    cycle.finish((1.004, 5, 1), 0.003, 0.02, 0.0045, 0.0002, 0.2515, 3)
    cycle.runqueue_wait0, cycle.steal0 = 0.001, 0.0
    rec = cycle.to_dict(t0=10.0)
    assert list(rec) == ["t", "wake_late_ms", "controller_ms", "to_controller_ms",
                         "controller_to_sent_ms", "xla_run_ms", "thread_cpu_ms",
                         "runqueue_wait_ms", "machine_steal_ms", "involuntary_switches",
                         "major_page_faults", "serial_write_ms", "gc_ms", "jax_compile_events",
                         "new_sdf"]
    assert rec == pytest.approx({
        "t": 0.5, "wake_late_ms": 10.0, "controller_ms": 6.0, "to_controller_ms": 1.0,
        "controller_to_sent_ms": 0.5, "xla_run_ms": 4.5, "thread_cpu_ms": 4.0,
        "runqueue_wait_ms": 2.0, "machine_steal_ms": 20.0, "involuntary_switches": 2,
        "major_page_faults": 1, "serial_write_ms": 0.2, "gc_ms": 1.5, "jax_compile_events": 1,
        "new_sdf": True}, abs=1e-9)
    cycle.begin(11.0, 11.0, (1.0, 3, 0), 0.25, 2)  # a hold: the controller did not run
    cycle.finish((1.0, 3, 0), 0.0, 0.0, 0.0045, 0.0, 0.25, 2)
    rec = cycle.to_dict(t0=10.0)
    assert [rec[k] for k in ("controller_ms", "to_controller_ms", "controller_to_sent_ms",
                             "xla_run_ms", "new_sdf")] == [None, None, None, None, False]
