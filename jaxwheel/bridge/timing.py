"""Deadline bookkeeping of the bridge's control loop, and a garbage-collector pause monitor.

:class:`LoopTimer` is pure bookkeeping: the loop passes it the clock readings, so the rules are
unit-tested with synthetic times. Tick ``k`` is scheduled at ``s_k = s_0 + k * period``; its
**deadline** is ``s_k + period`` (the next tick's scheduled start). A **deadline miss** is a
tick whose command (the controller's, or the zero velocity of a hold or a stop) was not written
to the chair before its deadline, counting

- ``late``: written after the deadline (a slow cycle, or a wake-up later than one period);
- ``skipped``: scheduled ticks that never ran because an earlier cycle ran past their start
  (the schedule keeps its phase: the loop resumes at the next scheduled time in the future);
- ``unsent``: ticks that ended without writing anything while the serial link was up.

Ticks during which the link was down (nothing can be written; the watchdog's ``serial`` stop
covers them) are counted apart as ``link_down_ticks``, not as misses.
"""

from __future__ import annotations

import gc
import math
import os
import time

import numpy as np


def percentiles(values, qs=(50, 99)) -> dict:
    """{"p50": .., "p99": .., "max": .., "n": ..} of a sequence (None entries when empty)."""
    if len(values) == 0:
        return {f"p{q}": None for q in qs} | {"max": None, "n": 0}
    a = np.asarray(values, dtype=float)
    return {f"p{q}": float(np.percentile(a, q)) for q in qs} | {"max": float(a.max()),
                                                               "n": int(a.size)}


class LoopTimer:
    """Schedule and deadline accounting of a fixed-rate loop (times in seconds, one clock)."""

    def __init__(self, period: float, first_tick: float, slow_fraction: float = 0.5,
                 max_slow_records: int = 200) -> None:
        self.period = float(period)
        self.next_tick = float(first_tick)
        self.slow_fraction = float(slow_fraction)
        self.max_slow_records = int(max_slow_records)
        self.ticks = 0
        self.late = 0
        self.skipped = 0
        self.unsent = 0
        self.link_down_ticks = 0
        self.periods: list[float] = []  # between consecutive tick starts
        self.lateness: list[float] = []  # tick start - scheduled start
        self.send_delays: list[float] = []  # command written - scheduled start
        self.slow: list[dict] = []  # cycles whose command went out after slow_fraction periods
        self.slow_total = 0
        self._prev_start: float | None = None
        self.scheduled = self.next_tick  # of the tick in progress

    @property
    def deadline_misses(self) -> int:
        return self.late + self.skipped + self.unsent

    def wait_time(self, now: float) -> float:
        """Seconds to sleep before the next tick (<= 0: due now)."""
        return self.next_tick - now

    def begin(self, start: float) -> float:
        """A tick starts at ``start``; returns its scheduled time."""
        self.scheduled = self.next_tick
        self.ticks += 1
        self.lateness.append(start - self.scheduled)
        if self._prev_start is not None:
            self.periods.append(start - self._prev_start)
        self._prev_start = start
        return self.scheduled

    def end(self, sent: float | None, done: float, link_down: bool = False,
            details: dict | None = None) -> bool:
        """The tick in progress ended at ``done``; ``sent`` is when its command was written (None:
        nothing written). Advances the schedule; returns True if the tick missed its deadline.
        ``details`` (phase timings) are kept for slow cycles."""
        deadline = self.scheduled + self.period
        missed = False
        if sent is None:
            if link_down:
                self.link_down_ticks += 1
            else:
                self.unsent += 1
                missed = True
        else:
            delay = sent - self.scheduled
            self.send_delays.append(delay)
            if sent > deadline:
                self.late += 1
                missed = True
            if delay > self.slow_fraction * self.period:
                self.slow_total += 1
                if len(self.slow) < self.max_slow_records:
                    rec = {"tick": self.ticks - 1, "send_delay_ms": round(1e3 * delay, 3),
                           "missed": missed}
                    if details:
                        rec.update(details)
                    self.slow.append(rec)
        self.next_tick = self.scheduled + self.period
        if self.next_tick <= done:  # ran past the next start(s): skip them, keep the phase
            n = math.floor((done - self.next_tick) / self.period) + 1
            self.skipped += n
            self.next_tick += n * self.period
        return missed

    def summary(self) -> dict:
        # (vectorised: the stats are flushed while the loop runs, and an hour's lists in Python
        # comprehensions held the GIL for ~50 ms per flush)
        periods = np.asarray(self.periods, dtype=float)
        period_err_ms = np.abs(periods - self.period) * 1e3
        return {
            "ticks": self.ticks,
            "achieved_rate_hz": (len(periods) / float(periods.sum())) if len(periods) else 0.0,
            "period_jitter_ms": percentiles(period_err_ms),
            "start_lateness_ms": percentiles(1e3 * np.asarray(self.lateness, dtype=float)),
            "send_delay_ms": percentiles(1e3 * np.asarray(self.send_delays, dtype=float)),
            "deadline_misses": self.deadline_misses,
            "deadline_miss_kinds": {"late": self.late, "skipped": self.skipped,
                                    "unsent": self.unsent},
            "link_down_ticks": self.link_down_ticks,
            "slow_cycles_total": self.slow_total,
            "slow_cycles": self.slow,
        }


class GcMonitor:
    """Times every garbage collection (any thread: a collection holds the GIL, so it stalls the
    control thread wherever it runs) through ``gc.callbacks``."""

    def __init__(self) -> None:
        self.count = [0, 0, 0]
        self.total_s = [0.0, 0.0, 0.0]
        self.max_s = [0.0, 0.0, 0.0]
        self.paused_s = 0.0  # running total, read by the loop around a cycle
        self._start = 0.0
        self._installed = False

    def _callback(self, phase: str, info: dict) -> None:
        if phase == "start":
            self._start = time.perf_counter()
            return
        dt = time.perf_counter() - self._start
        g = int(info.get("generation", 2))
        self.count[g] += 1
        self.total_s[g] += dt
        self.max_s[g] = max(self.max_s[g], dt)
        self.paused_s += dt

    def install(self) -> GcMonitor:
        if not self._installed:
            gc.callbacks.append(self._callback)
            self._installed = True
        return self

    def uninstall(self) -> None:
        if self._installed:
            gc.callbacks.remove(self._callback)
            self._installed = False

    def summary(self) -> dict:
        return {f"gen{g}": {"count": self.count[g], "total_ms": round(1e3 * self.total_s[g], 3),
                            "max_ms": round(1e3 * self.max_s[g], 3)} for g in range(3)}


class ThreadSchedStat:
    """The calling thread's scheduler counters (Linux /proc/thread-self/schedstat): seconds on a
    CPU and seconds runnable but waiting for one. Open in the thread that reads it; both read
    0.0 where unavailable."""

    def __init__(self) -> None:
        try:
            self.fd = os.open("/proc/thread-self/schedstat", os.O_RDONLY)
        except OSError:
            self.fd = -1

    def read(self) -> tuple[float, float]:
        if self.fd < 0:
            return 0.0, 0.0
        try:
            fields = os.pread(self.fd, 128, 0).split()
            return int(fields[0]) * 1e-9, int(fields[1]) * 1e-9
        except (OSError, ValueError, IndexError):
            return 0.0, 0.0

    def close(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


class StealClock:
    """Seconds the hypervisor ran something else while this machine's CPUs wanted to run (the
    ``steal`` column of /proc/stat, summed over CPUs, 10 ms resolution); 0.0 where
    unavailable. A virtual machine's stolen time stalls even real-time threads."""

    def __init__(self) -> None:
        try:
            self.fd = os.open("/proc/stat", os.O_RDONLY)
            self.tick = 1.0 / os.sysconf("SC_CLK_TCK")
        except (OSError, ValueError):
            self.fd = -1

    def read(self) -> float:
        if self.fd < 0:
            return 0.0
        try:
            fields = os.pread(self.fd, 256, 0).split(b"\n", 1)[0].split()
            return int(fields[8]) * self.tick
        except (OSError, ValueError, IndexError):
            return 0.0

    def close(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


def thread_cpu_and_switches() -> tuple[float, int, int]:
    """(CPU seconds of the calling thread, its involuntary context switches, its page faults
    that had to read from disk (major faults), so far)."""
    try:
        import resource

        ru = resource.getrusage(resource.RUSAGE_THREAD)
        return ru.ru_utime + ru.ru_stime, ru.ru_nivcsw, ru.ru_majflt
    except (ImportError, AttributeError, OSError):
        return time.thread_time(), 0, 0
