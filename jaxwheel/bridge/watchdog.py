"""The bridge's watchdog: decides, every control tick, whether the chair may move.

Faults (each gives a reason string; any fault -> zero velocity at once):

- ``serial``: the link is down (a read or write failed, or the port is not open yet);
- ``odometry``: no data set 1 for more than ``odom_stale_periods`` control periods;
- ``scans``: no scan for more than ``scan_stale_s`` (when scans are required);
- ``overrun``: the last controller step took longer than ``overrun_periods`` periods;
- ``nan``: the controller produced a non-finite command or reported status ``nan``.

Motion resumes only after every fault has been clear for ``resume_after_s`` (so a flapping link
does not make the chair lurch). Every transition into a stop is recorded with its reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from jaxwheel.bridge.config import WatchdogConfig


@dataclass
class StopEvent:
    t: float  # seconds since the bridge started
    reason: str
    kind: str
    odom_age_ms: float
    scan_age_ms: float
    tick_lateness_ms: float = 0.0  # how late the control tick that saw the fault started

    def as_dict(self) -> dict:
        return {"t": round(self.t, 4), "kind": self.kind, "reason": self.reason,
                "odom_age_ms": round(self.odom_age_ms, 2), "scan_age_ms": round(self.scan_age_ms, 2),
                "tick_lateness_ms": round(self.tick_lateness_ms, 2)}


@dataclass
class Watchdog:
    cfg: WatchdogConfig
    period_s: float
    scans_required: bool
    t0: float
    stops: list[StopEvent] = field(default_factory=list)
    faulted: bool = False
    _clear_since: float = -math.inf
    _last_kind: str = ""
    _pending: list[tuple[str, str]] = field(default_factory=list)

    @property
    def odom_limit_s(self) -> float:
        return self.cfg.odom_stale_periods * self.period_s

    def report(self, kind: str, reason: str) -> None:
        """A fault seen outside :meth:`check` (controller overrun / NaN, write failure)."""
        self._pending.append((kind, reason))

    def check(self, now: float, link_up: bool, link_error: str, odom_time: float,
              scan_time: float, lateness_s: float = 0.0) -> tuple[bool, str, str]:
        """-> (may_move, kind, reason) for this tick; records stop transitions."""
        faults = list(self._pending)
        self._pending.clear()
        odom_age = now - odom_time
        scan_age = now - scan_time
        if not link_up:
            faults.append(("serial", f"serial link down: {link_error or 'not connected'}"))
        if odom_age > self.odom_limit_s:
            faults.append(("odometry", f"stale odometry: last data set 1 {1e3 * odom_age:.0f} ms "
                                       f"ago (> {self.cfg.odom_stale_periods:g} periods = "
                                       f"{1e3 * self.odom_limit_s:.0f} ms)"))
        if self.scans_required and scan_age > self.cfg.scan_stale_s:
            faults.append(("scans", f"stale scans: last scan {scan_age:.2f} s ago "
                                    f"(> {self.cfg.scan_stale_s:g} s)"))
        if faults:
            kind, reason = faults[0]
            if not self.faulted or kind != self._last_kind:
                self.stops.append(StopEvent(now - self.t0, reason, kind, 1e3 * odom_age,
                                            1e3 * scan_age if math.isfinite(scan_age) else -1.0,
                                            1e3 * lateness_s))
            self.faulted = True
            self._last_kind = kind
            self._clear_since = math.inf
            return False, kind, reason
        if self.faulted:
            if self._clear_since == math.inf or self._clear_since == -math.inf:
                self._clear_since = now
            if now - self._clear_since < self.cfg.resume_after_s:
                return False, "resuming", "waiting for inputs to stay fresh"
            self.faulted = False
            self._last_kind = ""
            return True, "resumed", ""
        return True, "", ""
