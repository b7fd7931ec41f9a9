"""What the bridge records about itself: stderr log lines, the start-up timeline, the run's
counters (the stats file) and the phase timings of each control cycle (slow-cycle records).

Standard library only (``main()`` logs before anything heavy is imported).
"""

from __future__ import annotations

import functools
import os
import sys
import time
from dataclasses import dataclass, field


@functools.cache
def process_start() -> float:
    """When this process was started (exec), on the monotonic clock (10 ms resolution, from
    /proc); the time of the first call where /proc is unavailable (``main()`` calls it first)."""
    now = time.monotonic()
    try:
        with open("/proc/self/stat") as f:
            start_ticks = int(f.read().rsplit(")", 1)[1].split()[19])
        age = time.clock_gettime(time.CLOCK_BOOTTIME) - start_ticks / os.sysconf("SC_CLK_TCK")
        return now - age if 0 <= age < 3600 else now
    except (OSError, ValueError, IndexError, AttributeError):
        return now


def log(msg: str) -> None:
    try:
        print(f"[bridge {time.monotonic() - process_start():8.3f}] {msg}", file=sys.stderr,
              flush=True)
    except (OSError, ValueError):
        pass  # a hung-up terminal (SIGHUP: EIO): the stop path must go on to its end


@dataclass
class RunRecord:
    """The run's counters, each filled by the thread where it happens (the stats file)."""

    startup: dict[str, float] = field(default_factory=dict)  # event -> s since process start
    commands_sent: int = 0
    first_command_s: float | None = None  # from the process start
    latencies: list[float] = field(default_factory=list)  # controller steps, seconds
    statuses: dict[str, int] = field(default_factory=dict)  # controller status -> cycles
    reconnects: int = 0
    plans: int = 0
    plan_failures: int = 0
    plan_ms: list[float] = field(default_factory=list)
    compile_events: int = 0  # JAX trace/lower/compile events once the loop runs
    compiles: list[dict] = field(default_factory=list)  # the first 50 of them
    machine_steal_s: float = 0.0  # hypervisor steal (all CPUs) while the loop ran
    arrived: bool = False
    startup_failed: bool = False

    def mark(self, event: str) -> None:
        """A start-up event (first occurrence only), in seconds since the process started."""
        if event not in self.startup:
            self.startup[event] = round(time.monotonic() - process_start(), 4)


def _ms(seconds: float, digits: int = 3) -> float:
    return round(1e3 * seconds, digits)


@dataclass(slots=True)
class CycleDiagnostics:
    """One control cycle's phase timings. One instance is reused for every cycle (nothing is
    allocated per tick): the loop fills the start readings, :meth:`Bridge.control_tick` the
    controller window and the write time, and only for a slow cycle the loop takes the end
    readings (:meth:`finish`) and turns it into the ``slow_cycles`` record (:meth:`to_dict`).
    """

    start: float = 0.0  # tick start (after the sleep)
    scheduled: float = 0.0
    runqueue_wait0: float = 0.0  # from before the sleep
    steal0: float = 0.0
    usage0: tuple[float, int, int] = (0.0, 0, 0)  # thread CPU s, involuntary switches, major faults
    gc0: float = 0.0
    compiles0: int = 0
    sent: float | None = None  # when this tick's command was written (None: nothing written)
    controller_start: float | None = None  # None: the controller did not run this tick
    controller_end: float = 0.0
    new_sdf: bool = False  # the controller packed a new map this tick
    # End readings, taken for slow cycles only.
    usage1: tuple[float, int, int] = (0.0, 0, 0)
    runqueue_wait1: float = 0.0
    steal1: float = 0.0
    xla_run_s: float | None = None  # the step's XLA run (None: no exported step)
    serial_write_s: float = 0.0
    gc1: float = 0.0
    compiles1: int = 0

    def begin(self, start: float, scheduled: float, usage: tuple[float, int, int], gc_s: float,
              compiles: int) -> None:
        self.start, self.scheduled, self.usage0 = start, scheduled, usage
        self.gc0, self.compiles0 = gc_s, compiles
        self.sent = None
        self.controller_start = None
        self.new_sdf = False

    def finish(self, usage: tuple[float, int, int], runqueue_wait: float, steal: float,
               xla_run_s: float | None, serial_write_s: float, gc_s: float,
               compiles: int) -> None:
        self.usage1, self.runqueue_wait1, self.steal1 = usage, runqueue_wait, steal
        self.xla_run_s, self.serial_write_s = xla_run_s, serial_write_s
        self.gc1, self.compiles1 = gc_s, compiles

    def to_dict(self, t0: float) -> dict:
        """The ``slow_cycles`` fields (ms; ``t`` in s since ``t0``)."""
        ran = self.controller_start is not None
        return {
            "t": round(self.start - t0, 4),
            "wake_late_ms": _ms(self.start - self.scheduled),
            "controller_ms": _ms(self.controller_end - self.controller_start) if ran else None,
            "to_controller_ms": _ms(self.controller_start - self.start) if ran else None,
            "controller_to_sent_ms": _ms(self.sent - self.controller_end) if ran else None,
            "xla_run_ms": _ms(self.xla_run_s) if ran and self.xla_run_s is not None else None,
            "thread_cpu_ms": _ms(self.usage1[0] - self.usage0[0]),
            # runnable but not running (preempted / throttled), wake-up included
            "runqueue_wait_ms": _ms(self.runqueue_wait1 - self.runqueue_wait0),
            "machine_steal_ms": _ms(self.steal1 - self.steal0, 1),
            "involuntary_switches": self.usage1[1] - self.usage0[1],
            "major_page_faults": self.usage1[2] - self.usage0[2],
            "serial_write_ms": _ms(self.serial_write_s),
            "gc_ms": _ms(self.gc1 - self.gc0),
            "jax_compile_events": self.compiles1 - self.compiles0,
            "new_sdf": self.new_sdf,
        }
