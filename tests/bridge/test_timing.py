"""Deadline bookkeeping of the control loop (synthetic clock readings: no wall-clock asserts),
the GC monitor, the manifest check without JAX, and the start-up hold of the bridge."""

from __future__ import annotations

import gc
import json
import math
import subprocess
import sys

import pytest
from _fakes import make_bridge, odometry_at
from hypothesis import given
from hypothesis import strategies as st

from jaxwheel.bridge.manifest import ChairGeometry
from jaxwheel.bridge.timing import GcMonitor, LoopTimer, percentiles

PERIOD = 0.05


def run_schedule(durations, sleep_overshoot=0.0, link_down=()):
    """Drive a LoopTimer like the bridge's loop: sleep to the next tick (plus an overshoot),
    run a cycle of the given duration, 'write' the command at its end."""
    timer = LoopTimer(PERIOD, first_tick=0.0, slow_fraction=0.5)
    now = 0.0
    starts = []
    for k, d in enumerate(durations):
        wait = timer.wait_time(now)
        if wait > 0:
            now += wait + sleep_overshoot
        scheduled = timer.begin(now)
        starts.append((scheduled, now))
        now += d
        down = k in link_down
        timer.end(None if down else now, now, link_down=down, details={"k": k})
    return timer, starts


def test_on_time_cycles_have_no_misses_and_exact_rate():
    timer, starts = run_schedule([0.01] * 40)
    s = timer.summary()
    assert s["deadline_misses"] == 0 and s["ticks"] == 40
    assert s["achieved_rate_hz"] == pytest.approx(20.0)
    assert s["period_jitter_ms"]["max"] == pytest.approx(0.0, abs=1e-9)
    assert [sch for sch, _ in starts] == pytest.approx([k * PERIOD for k in range(40)])
    assert s["slow_cycles"] == []


def test_a_long_cycle_is_one_late_miss_plus_the_ticks_it_swallowed():
    # Cycle 3 takes 2.6 periods: its command is late, ticks 4 and 5 never run (skipped), and the
    # loop resumes on the original phase at tick 6.
    timer, starts = run_schedule([0.01, 0.01, 0.01, 2.6 * PERIOD, 0.01, 0.01])
    s = timer.summary()
    assert s["deadline_miss_kinds"] == {"late": 1, "skipped": 2, "unsent": 0}
    assert s["deadline_misses"] == 3
    assert starts[4][0] == pytest.approx(6 * PERIOD)  # phase kept
    assert [c["k"] for c in s["slow_cycles"]] == [3] and s["slow_cycles"][0]["missed"]


def test_slow_but_in_time_is_recorded_not_missed():
    timer, _ = run_schedule([0.01, 0.8 * PERIOD, 0.01])
    s = timer.summary()
    assert s["deadline_misses"] == 0
    assert len(s["slow_cycles"]) == 1 and not s["slow_cycles"][0]["missed"]
    assert s["slow_cycles"][0]["send_delay_ms"] == pytest.approx(40.0)


def test_a_late_wake_up_counts_from_the_scheduled_start():
    # Woken 1.2 periods late, a 1 ms cycle still writes after its deadline.
    timer = LoopTimer(PERIOD, first_tick=0.0)
    scheduled = timer.begin(1.2 * PERIOD)
    assert scheduled == 0.0
    assert timer.end(1.2 * PERIOD + 0.001, 1.2 * PERIOD + 0.001)
    s = timer.summary()
    assert s["deadline_miss_kinds"] == {"late": 1, "skipped": 1, "unsent": 0}
    assert s["start_lateness_ms"]["max"] == pytest.approx(60.0)


def test_nothing_written_is_a_miss_unless_the_link_is_down():
    timer, _ = run_schedule([0.01] * 4, link_down={1})
    s = timer.summary()
    assert s["link_down_ticks"] == 1 and s["deadline_misses"] == 0
    t = LoopTimer(PERIOD, 0.0)
    t.begin(0.0)
    assert t.end(None, 0.01, link_down=False)
    assert t.summary()["deadline_miss_kinds"]["unsent"] == 1


@given(st.lists(st.tuples(st.integers(0, 3), st.floats(0.02, 0.8)), min_size=1, max_size=60),
       st.sampled_from([0.0, 0.013, 0.137]))
def test_accounting_matches_a_slot_by_slot_reference(cycles, overshoot):
    """Against an independent slot model: a tick is late when its write comes after its slot's
    end; after a cycle ending at time t the loop runs the first slot starting after t, and every
    slot passed over is a skipped miss. (Fractions and overshoots never sum to a whole period,
    so no cycle ends exactly on a slot boundary.)"""
    durations = [(n + frac) * PERIOD for n, frac in cycles]
    timer, _ = run_schedule(durations, sleep_overshoot=overshoot * PERIOD)
    slot, now, late, skipped = 0, 0.0, 0, 0
    for d in durations:
        t_slot = slot * PERIOD
        start = t_slot + overshoot * PERIOD if now < t_slot else now
        done = start + d
        late += done > t_slot + PERIOD
        following = max(slot + 1, math.floor(done / PERIOD) + 1)
        skipped += following - slot - 1
        slot, now = following, done
    s = timer.summary()
    assert s["ticks"] == len(durations)
    assert s["deadline_miss_kinds"] == {"late": late, "skipped": skipped, "unsent": 0}
    assert s["deadline_misses"] == late + skipped


def test_percentiles_of_nothing_and_of_values():
    assert percentiles([]) == {"p50": None, "p99": None, "max": None, "n": 0}
    p = percentiles([1.0, 2.0, 3.0])
    assert p["p50"] == 2.0 and p["max"] == 3.0 and p["n"] == 3


def test_gc_monitor_times_collections_of_each_generation():
    mon = GcMonitor().install()
    try:
        before = list(mon.count)
        gc.collect(0)
        gc.collect(2)
        assert mon.count[0] >= before[0] + 1 and mon.count[2] >= before[2] + 1
        assert mon.paused_s > 0 and math.isfinite(mon.paused_s)
        assert mon.summary()["gen2"]["count"] == mon.count[2]
    finally:
        mon.uninstall()


def test_manifest_is_verified_without_importing_jax(artifact_dir):
    """The bridge verifies the artifact and starts its I/O before JAX loads."""
    code = (
        "import sys, json\n"
        "from jaxwheel.bridge.manifest import ChairGeometry, check_expectations, read_manifest\n"
        f"m = read_manifest({str(artifact_dir)!r})\n"
        f"check_expectations(m, {str(artifact_dir)!r}, 20.0, (120, 120))\n"
        "print(json.dumps([ChairGeometry.from_manifest(m), 'jax' in sys.modules]))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr[-2000:]
    geometry, jax_loaded = json.loads(out.stdout)
    assert not jax_loaded
    m = json.loads((artifact_dir / "manifest.json").read_text())
    # Every field from the manifest's robot parameters; fields an older manifest may lack
    # (the footprint for the cloud self-filter, the mount height) fall back to their defaults.
    defaults = ChairGeometry._field_defaults
    assert geometry == [m["robot"][k] if k in m["robot"] else defaults[k]
                        for k in ChairGeometry._fields]
    assert set(ChairGeometry._fields) - set(defaults) == {"wheel_radius", "tread", "lidar_x",
                                                         "lidar_y", "lidar_yaw"}


def test_inputs_stale_from_start_up_hold_still_without_a_stop():
    """Odometry that went stale while the artifact loaded (nothing has moved yet) means 'hold
    still until fresh', not a watchdog stop; once a command went out, it is a stop."""
    bridge = make_bridge()
    now = bridge.t0 + 2.0
    odometry_at(bridge, now - 10 * bridge.period)  # stale: > 3 periods
    bridge.control_tick(now)
    assert bridge.link.sent == [(0.0, 0.0)] and bridge.cycle.sent is not None
    assert bridge.watchdog.stops == [] and not bridge.record.startup_failed
    odometry_at(bridge, now)  # fresh, but no goal: hold still, no stop either
    bridge.control_tick(now)
    assert len(bridge.link.sent) == 2 and bridge.watchdog.stops == []
    bridge.record.commands_sent = 1  # the chair has been commanded: staleness now stops it
    bridge.control_tick(now + 10 * bridge.period)
    assert [s.kind for s in bridge.watchdog.stops] == ["odometry"]
    assert len(bridge.link.sent) == 3


def test_start_up_hold_gives_up_after_the_start_up_timeout():
    bridge = make_bridge(startup_timeout_s=1.0)
    now = bridge.t0 + 1.5
    odometry_at(bridge, now - 10 * bridge.period)
    bridge.control_tick(now)
    assert bridge.record.startup_failed and not bridge.running and bridge.watchdog.stops == []


def test_early_start_up_priority_matches_the_config_default():
    from jaxwheel.bridge import priorities
    from jaxwheel.bridge.config import BridgeConfig, WatchdogConfig

    default = BridgeConfig(watchdog=WatchdogConfig(scan_stale_s=0.0)).startup_nice
    assert priorities.DEFAULT_STARTUP_NICE == default


def test_loop_nice_sets_the_control_path_and_the_session(monkeypatch):
    """The control thread (the caller), the serial reader and XLA's threads get loop_nice, the
    session's autogroup too; other threads keep theirs. A positive nice needs no privilege; the
    autogroup write is intercepted (it would lower the whole test session)."""
    import os
    import threading

    from jaxwheel.bridge import priorities

    groups = []
    monkeypatch.setattr(priorities, "set_autogroup_nice", groups.append)
    bridge = make_bridge(loop_nice=7)
    ready, done, result = threading.Event(), threading.Event(), {}

    def idle(name):
        result[name] = threading.get_native_id()
        ready.set()
        done.wait(5)

    serial = threading.Thread(target=idle, args=("serial",))
    other = threading.Thread(target=idle, args=("other",))
    for t in (serial, other):
        ready.clear()
        t.start()
        ready.wait(5)
    bridge.priorities.serial_tid = result["serial"]
    xla_like = result["other"]
    # Only the threads of this test: XLA's own threads of the test process stay untouched.
    monkeypatch.setattr(priorities, "native_threads", lambda parts: [])

    def control():
        result["before"] = os.getpriority(os.PRIO_PROCESS, 0)
        result["set"] = bridge.priorities.prioritize_control_path()
        result["again"] = bridge.priorities.prioritize_control_path()
        result["control"] = os.getpriority(os.PRIO_PROCESS, 0)

    t = threading.Thread(target=control)
    t.start()
    t.join(5)
    try:
        assert result["set"] == 2 and result["again"] == 0  # control + serial, once
        assert result["control"] == 7 != result["before"]
        assert os.getpriority(os.PRIO_PROCESS, result["serial"]) == 7
        assert os.getpriority(os.PRIO_PROCESS, xla_like) == result["before"]  # not listed
        assert groups == [7] and bridge.priorities.loop_nice_applied
    finally:
        done.set()
        serial.join(5)
        other.join(5)


def test_loop_nice_zero_changes_nothing(monkeypatch):
    from jaxwheel.bridge import priorities

    groups = []
    monkeypatch.setattr(priorities, "set_autogroup_nice", groups.append)
    bridge = make_bridge(loop_nice=0)
    assert bridge.priorities.prioritize_control_path() == 0
    assert groups == [] and bridge.priorities.loop_nice_applied is None


class _FailingPlanner:
    """A planner process that never finds a path (the goal is unreachable)."""

    def __init__(self) -> None:
        self.requests: list = []
        self._reply = None

    def wait_ready(self, timeout: float) -> str:
        return ""

    def send(self, request) -> None:
        import numpy as np

        from jaxwheel.bridge.planner_worker import PlanReply

        self.requests.append(request)
        self._reply = PlanReply(request.seq, None, np.zeros((4, 4), np.float32), "no path", 1.0)

    def poll_reply(self, timeout: float):
        reply, self._reply = self._reply, None
        return reply


def test_a_failing_planner_is_asked_again_on_the_plan_clock_not_at_once():
    import threading
    import time

    bridge = make_bridge(plan_rate_hz=2.0, goal=[5.0, 0.0, 0.0])
    bridge.planner = planner = _FailingPlanner()
    odometry_at(bridge, time.monotonic())
    thread = threading.Thread(target=bridge.planner_thread, daemon=True)
    thread.start()
    time.sleep(1.2)  # 2 Hz: the first request and two or three on the clock
    bridge.request_stop()
    bridge.inputs.wake_planner.set()
    thread.join(timeout=5.0)
    assert not thread.is_alive()
    # Asked again at once after each failure, it made hundreds of requests in this time.
    assert 1 <= len(planner.requests) <= 5
    assert all(r.plan_first for r in planner.requests)  # still no path: every try is a new plan
    assert bridge.record.plan_failures == len(planner.requests) and bridge.record.plans == 0
