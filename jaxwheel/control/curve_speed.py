"""A forward reference that slows down where the path curves (issue 24, docs/comfort.md).

At ``nominal_speed`` a path of curvature k asks for a turn rate ``nominal_speed * k``; where
that exceeds the chair's w limit the MPC sits saturated through the corner and overshoots out of
it (the saturated-w time and the w reversals of the comfort metrics). Here the reference speed
along the path is capped at ``turn_rate / |k(s)|``, braked towards each cap at ``decel`` (and
to rest at the goal, like :func:`jaxwheel.control.reference.remaining_profile`), so the turn
rate the reference asks for stays at ``turn_rate`` (below the limit: room to correct).

Curvature is the heading change over a centred window of ``window_m`` metres of arclength (the
unsmoothed A* path's headings jump at its vertices; a window spreads each corner over it).
Vectorised: the travel time t(s) = integral ds / v(s) on a grid of the path, inverted at the
horizon's times by interpolation.
"""

from __future__ import annotations

import numpy as np

# Grid step (m) of the speed profile and its floor (m/s: keeps 1 / v finite at rest).
_GRID_M = 0.02
_V_FLOOR = 1e-3


def path_curvature(arclength: np.ndarray, unwrapped_heading: np.ndarray, s: np.ndarray,
                   window_m: float) -> np.ndarray:
    """|heading change| / window over [s - window/2, s + window/2] (clipped to the path)."""
    lo = np.maximum(s - 0.5 * window_m, arclength[0])
    hi = np.minimum(s + 0.5 * window_m, arclength[-1])
    dtheta = np.interp(hi, arclength, unwrapped_heading) - np.interp(lo, arclength,
                                                                      unwrapped_heading)
    return np.abs(dtheta) / np.maximum(hi - lo, 1e-6)


def speed_profile(s: np.ndarray, total: float, curvature: np.ndarray, nominal_speed: float,
                  turn_rate: float, decel: float) -> np.ndarray:
    """Reference speed on the grid ``s`` (ascending, ending at ``total``): min(nominal,
    turn_rate / |k|), then every cap ahead (and rest at the goal) braked back at ``decel``:
    v(s) = min over s' >= s of sqrt(cap(s')^2 + 2 decel (s' - s))."""
    cap = np.minimum(nominal_speed, turn_rate / np.maximum(curvature, 1e-9))
    cap = np.append(cap, 0.0)  # at rest at the goal
    ahead = np.append(s, total)
    reach = cap[None, :] ** 2 + 2.0 * decel * (ahead[None, :] - s[:, None])
    reach = np.where(ahead[None, :] >= s[:, None], reach, np.inf)
    return np.sqrt(reach.min(axis=1))


def capped_progress(arclength: np.ndarray, unwrapped_heading: np.ndarray, s0: float,
                    times: np.ndarray, nominal_speed: float, goal_decel: float,
                    turn_rate: float, window_m: float) -> np.ndarray:
    """Arclength of the reference at ``times`` from ``s0``, at the curvature-capped speed."""
    total = float(arclength[-1])
    reach = min(total, s0 + nominal_speed * float(times[-1]) + 1e-6)
    # the grid covers what the horizon can reach, plus the braking distance to anything beyond
    look = min(total, reach + nominal_speed ** 2 / (2.0 * goal_decel))
    s = np.linspace(s0, look, max(int(np.ceil((look - s0) / _GRID_M)) + 1, 2))
    k = path_curvature(arclength, unwrapped_heading, s, window_m)
    v = speed_profile(s, total, k, nominal_speed, turn_rate, goal_decel)
    dt = np.diff(s) * 2.0 / np.maximum(v[:-1] + v[1:], _V_FLOOR)  # trapezoid on 1 / v
    t = np.concatenate([[0.0], np.cumsum(dt)])
    return np.interp(times, t, s)
