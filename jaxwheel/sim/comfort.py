"""Ride comfort of one episode, from the executed (true) motion (numpy/scipy, after the loop).

:func:`comfort_metrics` ``(t, pose, velocity, ...) -> dict`` is the summary's ``comfort`` entry
(``summary.json``, ``results.json``; the aggregate app's comfort columns):

=============================  =================================================================
key                            definition
=============================  =================================================================
total_heading_change_rad       sum of |heading change| of the true pose
excess_rotation_rad            total_heading_change_rad minus the plan's rotation (its heading
                               changes plus the initial alignment from the start heading),
                               floored at 0: the paper-table measure (Table 2's "*" beyond
                               1.57 rad); here against the first global plan of the episode
w_saturated_fraction           fraction of control steps with |w| >= saturation_fraction x the
                               robot's w limit on that side
w_reversals                    sign changes of w between |w| > reversal_band (hysteresis: a
                               w dithering inside the band is not counted)
lin_accel_rms / _p95           dv/dt (m/s^2), RMS and 95th percentile of |.|
ang_accel_rms / _p95           dw/dt (rad/s^2)
lin_jerk_rms / _p95            d2v/dt2 (m/s^3)
ang_jerk_rms / _p95            d2w/dt2 (rad/s^3)
lat_accel_rms / _p95           v w (m/s^2), the centripetal acceleration at the rotation centre
seat_wd_rms_x / _y             frequency-weighted RMS (m/s^2) of the seat's fore-aft and lateral
                               acceleration, ISO 2631-1 weighting W_d (below)
seat_wd_rms                    sqrt(a_wx^2 + a_wy^2), k_x = k_y = 1 (the comfort factors of the
                               seat surface's translations, ISO 2631-1:1997 Annex C; the health
                               guidance would use 1.4)
=============================  =================================================================

Differences are of the true velocity (v, w) sampled every control period (dt): accelerations
and jerks are first and second differences / dt, so they resolve motion below 1 / (2 dt) (5 Hz
at 10 Hz). A trajectory with fewer than 3 samples has no second difference: every metric is
None and ``null_reason`` says why (the tables then leave the episode out, never NaN).

The seat's acceleration: the point (seat_x_m, seat_y_m) in base_link on a rigid body turning at
w about the rotation centre moving at v: a_x = dv/dt - w^2 x - (dw/dt) y, a_y = v w + (dw/dt) x
- w^2 y (base_link axes). The W_d weighting is the analog filter of ISO 2631-1:1997 Annex A
(Table A.2, W_d: band limits f1 = 0.4 Hz, f2 = 100 Hz, Q = 1/sqrt 2; a-v transition f3 = f4 =
2.0 Hz, Q4 = 0.63; no upward step), the product H_h H_l H_t of eqs. A.1-A.3, simulated on the
piecewise-linear acceleration signal (scipy.signal.lsim): the exact response of the analog
filter, no bilinear warping (the control rate is only 5x its 2 Hz corner).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from jaxwheel.angles import wrap_mod as wrap
from jaxwheel.errors import require

MIN_SAMPLES = 3  # a second difference needs three samples

# ISO 2631-1:1997 Annex A, Table A.2, weighting W_d (horizontal, seated): Hz and quality factors.
WD_F1, WD_F2, WD_Q12 = 0.4, 100.0, 1.0 / math.sqrt(2.0)
WD_F3, WD_F4, WD_Q4 = 2.0, 2.0, 0.63

METRIC_KEYS = (
    "total_heading_change_rad", "excess_rotation_rad", "w_saturated_fraction", "w_reversals",
    "lin_accel_rms", "lin_accel_p95", "ang_accel_rms", "ang_accel_p95",
    "lin_jerk_rms", "lin_jerk_p95", "ang_jerk_rms", "ang_jerk_p95",
    "lat_accel_rms", "lat_accel_p95", "seat_wd_rms_x", "seat_wd_rms_y", "seat_wd_rms",
)


@dataclass
class ComfortConfig:
    """How the comfort metrics are measured (``sim.comfort``; see :mod:`jaxwheel.sim.comfort`)."""

    # |w| at or above this fraction of the robot's w limit counts as saturated (the lagged
    # drive approaches a saturated command asymptotically: 0.95 of it after 3 time constants).
    saturation_fraction: float = 0.95
    # A reversal of w is counted when w crosses from above +band to below -band (or back):
    # 0.02 rad/s = a tenth of the WHILL's 0.2 rad/s limit, above the odometry-free true w's
    # numerical noise.
    reversal_band: float = 0.02  # rad/s
    # The seat's centre in base_link (the rear axle's middle for the WHILL). Assumption: the
    # seat is centred on the footprint rectangle (x in [-0.25, 0.735] m: centre 0.24 m).
    seat_x_m: float = 0.24
    seat_y_m: float = 0.0

    def __post_init__(self) -> None:
        require(0.0 < self.saturation_fraction <= 1.0, "comfort.saturation_fraction",
                f"must be in (0, 1], got {self.saturation_fraction}")
        require(self.reversal_band >= 0.0, "comfort.reversal_band",
                f"must be >= 0 rad/s, got {self.reversal_band}")
        require(math.isfinite(self.seat_x_m) and math.isfinite(self.seat_y_m),
                "comfort.seat_x_m", f"seat position must be finite, got "
                f"({self.seat_x_m}, {self.seat_y_m})")


def null_metrics(reason: str) -> dict[str, Any]:
    """Every metric None, with the reason (too short a trajectory, an episode that never ran)."""
    return {**{k: None for k in METRIC_KEYS}, "null_reason": reason}


def total_rotation(theta: np.ndarray) -> float:
    """Sum of |heading change| along a heading sequence [rad]."""
    theta = np.asarray(theta, float)
    return float(np.sum(np.abs(wrap(np.diff(theta))))) if theta.size > 1 else 0.0


def plan_rotation(plan_poses: np.ndarray, start_heading: float) -> float:
    """How much following a plan turns [rad]: its heading changes plus the initial alignment."""
    poses = np.asarray(plan_poses, float).reshape(-1, 3)
    if poses.shape[0] == 0:
        return 0.0
    return total_rotation(poses[:, 2]) + abs(float(wrap(poses[0, 2] - start_heading)))


def rms_p95(x: np.ndarray) -> tuple[float, float]:
    a = np.abs(np.asarray(x, float))
    return float(np.sqrt(np.mean(a * a))), float(np.percentile(a, 95))


def reversals(w: np.ndarray, band: float) -> int:
    """Sign changes of w between excursions beyond +-band (hysteresis)."""
    signs = np.sign(w[np.abs(w) > band])
    return int(np.count_nonzero(np.diff(signs))) if signs.size > 1 else 0


def saturated_fraction(w: np.ndarray, w_min: float, w_max: float, fraction: float) -> float:
    hit = (w >= fraction * w_max) | (w <= fraction * w_min)
    return float(np.mean(hit))


@lru_cache(maxsize=1)
def wd_filter() -> tuple[np.ndarray, np.ndarray]:
    """W_d as analog (numerator, denominator) polynomials in s (ISO 2631-1 Annex A)."""
    w1, w2, w3, w4 = (2.0 * math.pi * f for f in (WD_F1, WD_F2, WD_F3, WD_F4))
    high = ([1.0, 0.0, 0.0], [1.0, w1 / WD_Q12, w1 * w1])  # H_h: band limit, high pass
    low = ([w2 * w2], [1.0, w2 / WD_Q12, w2 * w2])  # H_l: band limit, low pass
    trans = ([w4 * w4 / w3, w4 * w4], [1.0, w4 / WD_Q4, w4 * w4])  # H_t: a-v transition
    num = np.polymul(np.polymul(high[0], low[0]), trans[0])
    den = np.polymul(np.polymul(high[1], low[1]), trans[1])
    return num, den


def wd_weighted_rms(accel: np.ndarray, dt: float) -> float:
    """RMS of the W_d-weighted acceleration (the analog filter on the linear interpolation)."""
    from scipy import signal

    a = np.asarray(accel, float)
    t = dt * np.arange(a.size)
    _, y, _ = signal.lsim(wd_filter(), a, t, interp=True)
    return float(np.sqrt(np.mean(np.square(y))))


def seat_acceleration(v, w, dt: float, seat_x: float, seat_y: float):
    """Fore-aft and lateral acceleration (base_link axes) of the seat point, per sample."""
    dv, dw = np.gradient(v, dt), np.gradient(w, dt)
    ax = dv - w * w * seat_x - dw * seat_y
    ay = v * w + dw * seat_x - w * w * seat_y
    return ax, ay


def comfort_metrics(t, pose, velocity, *, plan_poses=None, w_limits=(-0.2, 0.2),
                    cfg: ComfortConfig | None = None) -> dict[str, Any]:
    """The comfort entry of one episode: ``t`` (T,), true ``pose`` (T, 3), true ``velocity``
    (T, 2); ``plan_poses`` (M, 3): the global plan the excess rotation is measured against
    (None: that metric is None); ``w_limits``: the robot's (w_min, w_max)."""
    cfg = cfg or ComfortConfig()
    t, pose, vel = (np.asarray(a, float) for a in (t, pose, velocity))
    if t.size < MIN_SAMPLES:
        return null_metrics(f"{t.size} samples: a second difference needs {MIN_SAMPLES}")
    dt = float(np.median(np.diff(t)))
    v, w = vel[:, 0], vel[:, 1]
    turned = total_rotation(pose[:, 2])
    excess = (None if plan_poses is None or len(plan_poses) == 0 else
              max(turned - plan_rotation(plan_poses, float(pose[0, 2])), 0.0))
    out: dict[str, Any] = {"total_heading_change_rad": turned, "excess_rotation_rad": excess,
                           "w_saturated_fraction": saturated_fraction(
                               w, float(w_limits[0]), float(w_limits[1]),
                               cfg.saturation_fraction),
                           "w_reversals": reversals(w, cfg.reversal_band)}
    for name, series in (("lin_accel", np.diff(v) / dt), ("ang_accel", np.diff(w) / dt),
                         ("lin_jerk", np.diff(v, 2) / dt**2), ("ang_jerk", np.diff(w, 2) / dt**2),
                         ("lat_accel", v * w)):
        out[f"{name}_rms"], out[f"{name}_p95"] = rms_p95(series)
    ax, ay = seat_acceleration(v, w, dt, cfg.seat_x_m, cfg.seat_y_m)
    out["seat_wd_rms_x"], out["seat_wd_rms_y"] = wd_weighted_rms(ax, dt), wd_weighted_rms(ay, dt)
    out["seat_wd_rms"] = math.hypot(out["seat_wd_rms_x"], out["seat_wd_rms_y"])
    out["null_reason"] = None
    return out


def record_comfort(record, robot, cfg: ComfortConfig | None = None) -> dict[str, Any]:
    """:func:`comfort_metrics` of an :class:`~jaxwheel.sim.record.EpisodeRecord` against its
    first global plan, with the robot's w limits."""
    plan = record.plans[0].poses if record.plans else None
    return comfort_metrics(record.t, record.pose_true, record.velocity_true, plan_poses=plan,
                           w_limits=(robot.w_min, robot.w_max), cfg=cfg)


# Shown in the evaluate app's table (all of them are in results.json's aggregate).
TABLE_KEYS = ("excess_rotation_rad", "w_saturated_fraction", "w_reversals", "ang_jerk_p95",
              "seat_wd_rms")


def comfort_aggregate(summaries: list[dict[str, Any]], confidence: float = 0.95
                      ) -> dict[str, dict[str, Any]]:
    """Per metric over the episodes that ran and have it (null ones left out): ``{"mean",
    "ci95": [low, high], "n"}`` with the seeded BCa bootstrap of :mod:`jaxwheel.stats`."""
    from jaxwheel.stats import bootstrap_ci

    ran = [s.get("comfort") or {} for s in summaries if s.get("outcome") != "error"]
    out = {}
    for key in METRIC_KEYS:
        values = [float(c[key]) for c in ran if c.get(key) is not None]
        iv = bootstrap_ci(values, confidence)
        out[key] = {"mean": iv.estimate, "ci95": [iv.low, iv.high], "n": iv.n}
    return out


def comfort_line(agg: dict[str, dict[str, Any]]) -> str:
    """``comfort: excess_rotation_rad 0.41 [0.22, 0.63] n=17  ...`` (None/NaN bounds: '-')."""
    def num(x):
        return f"{x:.3g}" if x is not None and math.isfinite(x) else "-"

    cells = [f"{k} {num(agg[k]['mean'])} [{num(agg[k]['ci95'][0])}, {num(agg[k]['ci95'][1])}] "
             f"n={agg[k]['n']}" for k in TABLE_KEYS if k in agg]
    return "comfort (mean [95% bootstrap CI]): " + "  ".join(cells)
