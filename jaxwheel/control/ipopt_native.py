"""The MPC's NLP built natively in CasADi and solved by Ipopt (or fatrop), no Python callbacks.

The same NLP as :mod:`jaxwheel.control.ipopt` (the callback route) and :func:`solve_mpc`:
controls u (N, 2) inside the input bounds of ``MPCSettings``, ``|u_k - u_{k-1}| <= (dv_max,
dw_max)`` (``u_{-1} = problem.u_prev``) when the MPC enforces acceleration limits, and the
objective :func:`jaxwheel.control.cost.total_cost`, every term written again as CasADi SX
expressions (an independent implementation, tested equal to the JAX one in float64 to 1e-9
relative: tests/control/test_ipopt_native.py). CasADi supplies the exact sparse derivatives.

API (stable: ``controller=ipopt_mpc`` builds on it)::

    nlp = NativeNLP(settings, options, grid_shape, n_via, n_moving)   # build once (~0.1-1 s)
    result = nlp.solve(problem, weights=None, warm=None, u0=None)     # every cycle
    result.controls        # (N, 2) float64
    result.status          # Ipopt's return status, e.g. "Solve_Succeeded"
    result.success         # status in SUCCESS (Solve_Succeeded, Solved_To_Acceptable_Level)
    result.iterations, result.ipopt_ms (the nlpsol call, stats t_wall_total),
    result.eval_ms (of ipopt_ms: CasADi's function evaluations), result.wall_ms (solve() whole)
    result.cost            # the native objective at the solution (= total_cost in float64)
    nlp.solve(next_problem, warm=result)   # warm start: primal x, lam_x, lam_g shifted a step

``NativeNLP.for_problem(settings, options, problem)`` reads the sizes from a problem.
A ``NativeNLP`` is keyed by (``MPCSettings``, ``IpoptSettings``, SDF grid shape, number of via
points, number of moving discs): everything else of the problem (pose, reference, via poses and
mask, margins, window, people, weights, the SDF's values, origin and resolution) is a parameter,
so a new map or a new cycle costs no construction (the SDF's values are converted for CasADi
again only when ``problem.field.values`` is another object: do not modify them in place). ``MPCSettings.cost`` fixes the footprint
model, the speed-dependent margin curve and the via steps, as in the JAX cost.

The obstacle term reads the SDF with the bilinear interpolation of
:func:`jaxwheel.control.cost.field_distance_grid` (same clamping, same values): the four corner
values of each point are gathered from the SDF's values (a parameter) with a symbolic index
(floor of the continuous cell index, no derivative) and weighted bilinearly in SX. CasADi's
``casadi.interpolant`` was measured and rejected for this (casadi 3.8.2): with the values as a
parameter ("parametric" linear interpolant) one lookup cost ~0.6 ms on a 160 x 160 grid (it
grows with the grid: 1 / 13 / 209 ms for 360 lookups at 20^2 / 80^2 / 160^2 cells, loaded
host), its ``batch_x`` option returned only the first point, and its Hessian drops the bilinear
cross term (v11 - v10 - v01 + v00; checked against finite differences); with the values
embedded (constant data) it is fast but every map update would rebuild the solver (~4-6 s).
The gradient and the Lagrangian's Hessian are SX functions of (z, p, corner values) handed to
Ipopt (``grad_f``, ``hess_lag``): exact, sparse, the corner values held. A grid above
``IpoptSettings.max_grid_cells`` cells is a ConfigError naming the shape (the SDF's values are
copied into the parameter vector at every solve).

Shooting (``IpoptSettings.shooting``): ``single`` (decision variables u only, the rollout
inside the expressions), ``multiple`` (states are decision variables too, the unicycle arc
as equality constraints; the default, chosen by measurement, see docs/ipopt.md) or
``stagewise`` (the optimal-control layout [s_0, u_0, ..., s_N] with the state carrying the
previous command and s_0 fixed by an equality, so that every term and constraint reads one
stage). ``IpoptSettings.solver`` ``fatrop`` solves the stage-wise form with CasADi's
structure-exploiting fatrop where the CasADi build provides it (manual structure; a layout
whose Hessian couples stages is refused, since fatrop would drop those entries).

Not thread-safe (a CasADi nlpsol object per instance).
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np

from jaxwheel.control.cost import CostSettings, CostWeights, MPCProblem
from jaxwheel.control.ipopt import (  # (names the extra if missing)
    IpoptSettings,
    casadi,
    ipopt_options,
    shift,
    warm_start_options,
)
from jaxwheel.control.mpc import MPCSettings
from jaxwheel.errors import ConfigError, JaxwheelError

SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
_SINC_POLY_BELOW = 0.1  # |w dt / 2| bound below which sinc is its Taylor polynomial (as JAX)


class NativeResult(NamedTuple):
    controls: np.ndarray  # (N, 2)
    cost: float  # objective at the solution (float64)
    status: str  # solver return status
    success: bool  # status in SUCCESS
    iterations: int
    ipopt_ms: float  # the nlpsol call (its own t_wall_total)
    eval_ms: float  # of ipopt_ms: CasADi function evaluations (f, g, derivatives)
    wall_ms: float  # the whole solve() call (parameters packed, warm start shifted)
    x: np.ndarray  # primal decision vector (warm start)
    lam_x: np.ndarray  # bound multipliers
    lam_g: np.ndarray  # constraint multipliers


# --- parameters ----------------------------------------------------------------------------


class _Layout:
    """Named blocks of the parameter vector (except the SDF values, a parameter of their own)."""

    def __init__(self, horizon: int, n_via: int, n_moving: int):
        n1 = horizon + 1
        self.blocks = {
            "x0": (3,), "u_prev": (2,), "reference": (n1, 3), "via_poses": (n_via, 3),
            "via_mask": (n_via,), "margin": (1,), "state_lo": (2,), "state_hi": (2,),
            "centres": (n_moving, n1, 2), "radii": (n_moving,), "mask": (n_moving,),
            "weights": (len(CostWeights._fields),), "origin": (3,), "resolution": (1,),
        }
        self.offsets, start = {}, 0
        for name, shape in self.blocks.items():
            size = int(np.prod(shape))
            self.offsets[name] = (start, size)
            start += size
        self.size = start

    def views(self, p):
        """Each block of the symbolic parameter vector ``p`` as a flat SX slice."""
        return {name: p[start:start + size] for name, (start, size) in self.offsets.items()}

    def pack(self, problem: MPCProblem, weights: CostWeights, margin: float) -> np.ndarray:
        f = problem.field
        values = {
            "x0": problem.x0, "u_prev": problem.u_prev, "reference": problem.reference,
            "via_poses": problem.via_poses, "via_mask": problem.via_mask, "margin": [margin],
            "state_lo": problem.state_lo, "state_hi": problem.state_hi,
            "centres": problem.moving.centres, "radii": problem.moving.radii,
            "mask": problem.moving.mask, "weights": [np.asarray(w) for w in weights],
            "origin": f.origin, "resolution": [f.resolution],
        }
        return np.concatenate([np.asarray(values[k], dtype=float).reshape(-1)
                               for k in self.blocks])


# --- the cost as SX expressions ------------------------------------------------------------


def _sinc_half(h, w_abs_max: float, dt: float):
    """sin(h)/h of the half turn h = w dt / 2, as the JAX rollout (polynomial when bounded)."""
    if 0.5 * dt * w_abs_max <= _SINC_POLY_BELOW:
        h2 = h * h  # Taylor to h^8: error < h^10/11! < 3e-18 at 0.1 rad
        return 1 - h2 / 6 * (1 - h2 / 20 * (1 - h2 / 42 * (1 - h2 / 72)))
    small = casadi.fabs(h) < 1e-3
    safe = casadi.if_else(small, 1.0, h)
    return casadi.if_else(small, 1 - h * h / 6, casadi.sin(safe) / safe)


def arc_step(state, v, w, dt: float, w_abs_max: float):
    """The unicycle's exact constant-(v, w) arc over dt from (x, y, theta) (SX, scalars)."""
    x, y, theta = state
    half = 0.5 * dt * w
    chord = v * dt * _sinc_half(half, w_abs_max, dt)
    return (x + chord * casadi.cos(theta + half), y + chord * casadi.sin(theta + half),
            theta + dt * w)


def rollout(x0, v, w, settings: CostSettings):
    """Poses k = 1..N as lists of SX scalars (x, y, theta) under controls v, w (lists)."""
    state, xs, ys, ts = (x0[0], x0[1], x0[2]), [], [], []
    for vk, wk in zip(v, w, strict=True):
        state = arc_step(state, vk, wk, settings.dt, settings.w_abs_max)
        xs.append(state[0])
        ys.append(state[1])
        ts.append(state[2])
    return xs, ys, ts


def _hinge2(x):
    return casadi.fmax(x, 0) ** 2


def _head_err(c, s, theta_ref):
    return 2 * (1 - (c * casadi.cos(theta_ref) + s * casadi.sin(theta_ref)))


def _step_margin(v, w, margin, settings: CostSettings):
    """:func:`jaxwheel.control.cost.step_margins` of one step (SX)."""
    if settings.min_obstacle_margin is None:
        return margin
    speed = casadi.fabs(v) + settings.speed_radius * casadi.fabs(w)
    low = casadi.fmin(settings.min_obstacle_margin, margin)
    ramp = (speed - settings.creep_speed) / (settings.full_speed - settings.creep_speed)
    return low + casadi.fmin(casadi.fmax(ramp, 0), 1) * (margin - low)


def grid_points(xs, ys, ts, prm, settings: CostSettings):
    """Continuous cell indices (column, row) of every obstacle-term point: lists (P N), in the
    order point-major (as the JAX concatenation)."""
    ox, oy, yaw = prm["origin"][0], prm["origin"][1], prm["origin"][2]
    res = prm["resolution"][0]
    cols, rows = [], []
    for bx, by in settings.part_offsets:
        for x, y, t in zip(xs, ys, ts, strict=True):
            c, s = casadi.cos(t), casadi.sin(t)
            px, py = x + c * bx - s * by, y + s * bx + c * by
            dx, dy = px - ox, py - oy
            cy, sy = casadi.cos(yaw), casadi.sin(yaw)
            cols.append((cy * dx + sy * dy) / res - 0.5)
            rows.append((-sy * dx + cy * dy) / res - 0.5)
    return cols, rows


def bilinear_corners(fc, fr, shape):
    """Clamped continuous indices -> (integer corner indices (c0, r0, c1, r1), weights (tc, tr)),
    as :func:`jaxwheel.control.cost.field_distance_grid` (floor has a zero derivative)."""
    h, w = shape
    fc = casadi.fmin(casadi.fmax(fc, 0), w - 1.0)
    fr = casadi.fmin(casadi.fmax(fr, 0), h - 1.0)
    r0 = casadi.fmin(casadi.fmax(casadi.floor(fr), 0), max(h - 2, 0))
    c0 = casadi.fmin(casadi.fmax(casadi.floor(fc), 0), max(w - 2, 0))
    c1 = c0 + (1 if w > 1 else 0)
    r1 = r0 + (1 if h > 1 else 0)
    return (c0, r0, c1, r1), (fc - c0, fr - r0)


def _bilinear(v00, v01, v10, v11, tc, tr):
    top = v00 + tc * (v01 - v00)
    bottom = v10 + tc * (v11 - v10)
    return top + tr * (bottom - top)


def cost_expression(v, w, xs, ys, ts, prm, distances, settings: CostSettings, prev=None,
                    step_controls=None):
    """The total cost (SX) from controls, poses k = 1..N and the SDF at the grid points
    (``distances``, list P N, order of :func:`grid_points`): the terms of
    :data:`jaxwheel.control.cost.TERMS`, weighted. ``prev`` (v, w lists: the command before
    each step; default u_prev, u_0, ...) and ``step_controls`` (the controls the speed-dependent
    margin of step k reads; default v, w) let the stage-wise layout read both from its
    augmented states (equal values on a feasible point, block-diagonal Hessian)."""
    n = len(v)
    wt = dict(zip(CostWeights._fields, casadi.vertsplit(prm["weights"]), strict=True))
    ref = casadi.reshape(prm["reference"], 3, n + 1).T  # (N+1, 3), row-major blocks
    cs = [casadi.cos(t) for t in ts]
    sn = [casadi.sin(t) for t in ts]
    pos = [(xs[k] - ref[k + 1, 0]) ** 2 + (ys[k] - ref[k + 1, 1]) ** 2 for k in range(n)]
    head = [_head_err(cs[k], sn[k], ref[k + 1, 2]) for k in range(n)]
    u_prev = prm["u_prev"]
    v_prev, w_prev = prev or ([u_prev[0]] + list(v[:-1]), [u_prev[1]] + list(w[:-1]))
    v_step, w_step = step_controls or (v, w)
    terms = {
        "lambda_": casadi.sum1(casadi.vertcat(*pos)),
        "beta": sum(vk * vk for vk in v),
        "heading": casadi.sum1(casadi.vertcat(*head)),
        "omega": sum(wk * wk for wk in w),
        "rate_v": sum((a - b) ** 2 for a, b in zip(v, v_prev, strict=True)),
        "rate_w": sum((a - b) ** 2 for a, b in zip(w, w_prev, strict=True)),
        "terminal": pos[-1],
        "terminal_heading": head[-1],
    }
    via = casadi.reshape(prm["via_poses"], 3, -1).T if prm["via_poses"].numel() else None
    via_pos = via_head = 0
    for j, step in enumerate(settings.via_steps):
        k, m = step - 1, prm["via_mask"][j]
        via_pos += m * ((xs[k] - via[j, 0]) ** 2 + (ys[k] - via[j, 1]) ** 2)
        via_head += m * _head_err(cs[k], sn[k], via[j, 2])
    terms["gamma"], terms["via_heading"] = via_pos, via_head
    margins = [_step_margin(v_step[k], w_step[k], prm["margin"][0], settings) for k in range(n)]
    obstacle = 0
    for i, d in enumerate(distances):
        obstacle += _hinge2(margins[i % n] - (d - settings.part_radius))
    terms["obstacle"] = obstacle
    lo = prm["state_lo"] + settings.bounds_margin
    hi = prm["state_hi"] - settings.bounds_margin
    terms["state_bounds"] = sum(
        _hinge2(lo[0] - x) + _hinge2(x - hi[0]) + _hinge2(lo[1] - y) + _hinge2(y - hi[1])
        for x, y in zip(xs, ys, strict=True))
    terms["moving_obstacle"] = _moving(xs, ys, cs, sn, prm, settings)
    return sum(wt[name] * term for name, term in terms.items())


def _moving(xs, ys, cs, sn, prm, settings: CostSettings):
    """Unweighted moving-disc penalty (:func:`jaxwheel.control.cost._moving_penalty`)."""
    n, k_mov = len(xs), prm["radii"].numel()
    if k_mov == 0:
        return 0
    centres = casadi.reshape(prm["centres"], 2, -1).T  # (K (N+1), 2)
    total = 0
    for bx, by in settings.circle_offsets:
        for k in range(n):
            px = xs[k] + cs[k] * bx - sn[k] * by
            py = ys[k] + sn[k] * bx + cs[k] * by
            for j in range(k_mov):
                row = j * (n + 1) + k + 1
                dx, dy = px - centres[row, 0], py - centres[row, 1]
                clear = casadi.sqrt(dx * dx + dy * dy + 1e-12) - settings.circle_radius
                clear = clear - prm["radii"][j]
                total += prm["mask"][j] * _hinge2(settings.moving_margin - clear)
    return total


# --- the NLP ---------------------------------------------------------------------------------


def _split_controls(z, horizon: int):
    return [z[2 * k] for k in range(horizon)], [z[2 * k + 1] for k in range(horizon)]


class _Symbols(NamedTuple):
    """The decision vector z, the parameters p, the poses the cost reads and the constraints
    (SX) of one layout (``IpoptSettings.shooting``)."""

    z: casadi.SX
    p: casadi.SX
    v: list
    w: list
    poses: tuple  # (xs, ys, ts), lists of SX over k = 1..N
    g: casadi.SX  # every constraint: arc gaps = 0, initial state = 0, rate limits in +-step
    rows: dict  # "gap" (N, nx) / "accel" (N, 2) / "init" (1, 5): rows of g (int arrays)
    stride: int  # decision entries per stage (z = N stages, then a tail of the last state)
    u_col: int  # column of v_k in a stage
    prev: tuple | None = None  # cost_expression's previous commands (None: u_prev, u_0, ...)
    step_controls: tuple | None = None  # cost_expression's margin controls (None: v, w)

    @property
    def n_dyn(self) -> int:
        return int(self.rows["gap"].size) if "gap" in self.rows else 0


def _stacked(blocks: list[tuple[str, list]]) -> tuple[casadi.SX, dict]:
    """Constraint rows from (name, list of SX) blocks in order -> (g, rows per name (k, width))."""
    rows, parts, start = {}, [], 0
    for name, block in blocks:
        rows.setdefault(name, []).append(np.arange(start, start + len(block)))
        parts += block
        start += len(block)
    g = casadi.vertcat(*parts) if parts else casadi.SX(0, 1)
    return g, {name: np.stack(r) for name, r in rows.items()}


def _rate_rows(v, w, prev_v, prev_w, k: int) -> list:
    return [v[k] - prev_v[k], w[k] - prev_w[k]]


def _symbols(settings: MPCSettings, layout: _Layout, shooting: str) -> _Symbols:
    n, accel = settings.horizon, settings.accel_limited
    p = casadi.SX.sym("p", layout.size)
    prm = layout.views(p)
    if shooting == "stagewise":
        return _stagewise_symbols(settings, p, prm)
    # single / multiple: u_0's rate row is u_0 itself (its bounds carry u_prev)
    if shooting == "single":
        z = casadi.SX.sym("u", 2 * n)
        v, w = _split_controls(z, n)
        poses, gaps, stride = rollout(prm["x0"], v, w, settings.cost), [], 2
    else:  # multiple shooting, stage-wise (u_k, x_{k+1}): [v_0, w_0, x_1, y_1, t_1, v_1, ...]
        z = casadi.SX.sym("z", 5 * n)
        v = [z[5 * k] for k in range(n)]
        w = [z[5 * k + 1] for k in range(n)]
        poses, stride = tuple([z[5 * k + i] for k in range(n)] for i in (2, 3, 4)), 5
        gaps, state = [], (prm["x0"][0], prm["x0"][1], prm["x0"][2])
        for k in range(n):
            nxt = arc_step(state, v[k], w[k], settings.cost.dt, settings.cost.w_abs_max)
            gaps.append(("gap", [poses[i][k] - nxt[i] for i in range(3)]))
            state = tuple(poses[i][k] for i in range(3))
    prev_v, prev_w = [0] + v[:-1], [0] + w[:-1]
    rates = [("accel", _rate_rows(v, w, prev_v, prev_w, k)) for k in range(n)] if accel else []
    g, rows = _stacked(gaps + rates)
    return _Symbols(z, p, v, w, poses, g, rows, stride, 0)


def _stagewise_symbols(settings: MPCSettings, p, prm) -> _Symbols:
    """fatrop's stage-wise OCP layout z = [s_0, u_0, s_1, u_1, ..., s_N]: the state
    s_k = (x, y, theta, v_{k-1}, w_{k-1}) carries the previous command, so every cost term and
    constraint reads one stage: s_0 = (x0, u_prev) is an equality, the rate limits are
    u_k - s_k[3:5] (stage k), the step-k terms read s_{k+1} (pose and, for the speed margin,
    u_k as its carried command), the gaps are s_{k+1} - F(s_k, u_k) (fatrop's sign)."""
    n, accel = settings.horizon, settings.accel_limited
    z = casadi.SX.sym("z", 7 * n + 5)
    s = [[z[7 * k + i] for i in range(5)] for k in range(n + 1)]
    v = [z[7 * k + 5] for k in range(n)]
    w = [z[7 * k + 6] for k in range(n)]
    poses = tuple([s[k + 1][i] for k in range(n)] for i in range(3))
    prev = ([s[k][3] for k in range(n)], [s[k][4] for k in range(n)])
    carried = ([s[k + 1][3] for k in range(n)], [s[k + 1][4] for k in range(n)])
    start = casadi.vertcat(prm["x0"], prm["u_prev"])
    blocks = []
    for k in range(n):
        nxt = arc_step(s[k][:3], v[k], w[k], settings.cost.dt, settings.cost.w_abs_max)
        blocks.append(("gap", [a - b for a, b in zip(s[k + 1], [*nxt, v[k], w[k]], strict=True)]))
        if k == 0:
            blocks.append(("init", [s[0][i] - start[i] for i in range(5)]))
        if accel:
            blocks.append(("accel", _rate_rows(v, w, *prev, k)))
    g, rows = _stacked(blocks)
    return _Symbols(z, p, v, w, poses, g, rows, 7, 5, prev, carried)


def _rollout_function(settings: MPCSettings, layout: _Layout) -> casadi.Function:
    """(u (2N,), p) -> poses k = 1..N as (x_1..x_N, y_1..y_N, theta_1..theta_N)."""
    u = casadi.SX.sym("u", 2 * settings.horizon)
    p = casadi.SX.sym("p", layout.size)
    v, w = _split_controls(u, settings.horizon)
    poses = rollout(layout.views(p)["x0"], v, w, settings.cost)
    return casadi.Function("rollout", [u, p], [casadi.vertcat(*[casadi.vertcat(*q) for q in poses])])


def check_grid(grid_shape, options: IpoptSettings) -> None:
    """ConfigError when the SDF grid has more cells than ``options.max_grid_cells``."""
    h, w = (int(s) for s in grid_shape)
    if h * w > options.max_grid_cells:
        raise ConfigError(
            f"ipopt.max_grid_cells: the map's SDF grid has {h} x {w} = {h * w} cells, above the "
            f"native NLP's interpolant limit of {options.max_grid_cells} (its values are "
            f"parameters copied at every solve); use a smaller map or raise the limit")


def _fatrop_structure(sym: _Symbols, horizon: int) -> dict:
    """fatrop's manual structure of the stage-wise layout: N stages of 5 states and 2 controls,
    a last stage of 5 states; stage 0's path constraints are the initial state (and its rate
    limit), stage k's its rate limit."""
    n_accel = sym.rows["accel"].shape[1] if "accel" in sym.rows else 0
    return {"structure_detection": "manual", "N": horizon, "nx": [5] * (horizon + 1),
            "nu": [2] * horizon + [0], "ng": [5 + n_accel] + [n_accel] * (horizon - 1) + [0]}


def _solver_options(options: IpoptSettings, sym: _Symbols, horizon: int) -> dict:
    common = {"print_time": False, "verbose": False, "record_time": True}
    if options.solver == "fatrop":
        return {**common, **_fatrop_structure(sym, horizon), "expand": False,
                "fatrop": {"tol": options.tol, "max_iter": options.max_iter,
                           "print_level": options.print_level}}
    ipopt = ipopt_options(options)
    if options.max_wall_time > 0:
        ipopt["max_wall_time"] = options.max_wall_time
    return {**common, "ipopt": ipopt}


def check_stage_hessian(hess: casadi.Sparsity, sym: _Symbols, horizon: int) -> None:
    """fatrop reads the Lagrangian's Hessian in per-stage blocks and silently drops entries
    outside them: refuse a layout whose Hessian couples two stages (a JaxwheelError)."""
    stage = np.minimum(np.arange(sym.z.numel()) // sym.stride, horizon)
    rows, cols = hess.get_triplet()
    bad = [(r, c) for r, c in zip(rows, cols, strict=True) if stage[r] != stage[c]]
    if bad:
        raise JaxwheelError(f"ipopt.solver=fatrop: the Lagrangian's Hessian couples stages "
                            f"({len(bad)} entries, first at z[{bad[0][0]}], z[{bad[0][1]}])")


def _cost_with_corners(sym: _Symbols, layout: _Layout, settings: CostSettings, shape):
    """(corner index function (z, p) -> (4M,), the corner values' symbol vq (4M,), the cost (SX)
    of z, p and vq): the obstacle term's bilinear lookup with the four corner values of each of
    its M points an input, in the order corners 00, 01, 10, 11 (flat indices r W + c)."""
    h, w = shape
    prm = layout.views(sym.p)
    cols, rows = grid_points(*sym.poses, prm, settings)
    m = len(cols)
    (c0, r0, c1, r1), (tc, tr) = bilinear_corners(casadi.vertcat(*cols), casadi.vertcat(*rows),
                                                  (h, w))
    corners = casadi.vertcat(r0 * w + c0, r0 * w + c1, r1 * w + c0, r1 * w + c1)
    corner_fn = casadi.Function("corners", [sym.z, sym.p], [corners])
    vq = casadi.SX.sym("vq", 4 * m)
    distances = [_bilinear(vq[i], vq[m + i], vq[2 * m + i], vq[3 * m + i], tc[i], tr[i])
                 for i in range(m)]
    return corner_fn, vq, cost_expression(sym.v, sym.w, *sym.poses, prm, distances, settings,
                                          sym.prev, sym.step_controls)


def _control_cost_function(settings: MPCSettings, layout: _Layout, shape) -> casadi.Function:
    """(u (2N,), parameters) -> (cost, gradient): the objective as a function of the controls
    alone (single shooting), for :meth:`NativeNLP.cost` whichever the NLP's shooting."""
    sym = _symbols(settings, layout, "single")
    corner_fn, vq, cost = _cost_with_corners(sym, layout, settings.cost, shape)
    fn = casadi.Function("control_cost", [sym.z, sym.p, vq], [cost, casadi.gradient(cost, sym.z)])
    u = casadi.MX.sym("u", sym.z.numel())
    params = casadi.MX.sym("p", layout.size + shape[0] * shape[1])
    p, values = params[: layout.size], params[layout.size:]
    return casadi.Function("control_cost", [u, params], fn.call([u, p, values[corner_fn(u, p)]]))


def _sx_derivatives(sym: _Symbols, vq, cost, g) -> dict:
    """SX functions of (z, p, vq[, lam_f, lam_g]): the cost, (cost, gradient) and the upper
    triangle of the Lagrangian's Hessian, with the corner values vq held (their derivative is
    zero: they change only where a point crosses into another cell); "full_hess": the whole
    Hessian (its sparsity is fatrop's stage check)."""
    lam_f, lam_g = casadi.SX.sym("lam_f"), casadi.SX.sym("lam_g", g.numel())
    lagrangian = lam_f * cost + (casadi.dot(lam_g, g) if g.numel() else 0)
    hess = casadi.hessian(lagrangian, sym.z)[0]
    ins = [sym.z, sym.p, vq]
    return {
        "cost": casadi.Function("cost", ins, [cost]),
        "grad": casadi.Function("cost_grad", ins, [cost, casadi.gradient(cost, sym.z)]),
        "hess": casadi.Function("hess_lagrangian", [*ins, lam_f, lam_g], [casadi.triu(hess)]),
        "full_hess": casadi.Function("full_hess", [*ins, lam_f, lam_g], [hess]),
    }


class NativeNLP:
    """The native NLP of one (MPCSettings, IpoptSettings, grid shape, via and disc counts)."""

    def __init__(self, settings: MPCSettings, options: IpoptSettings, grid_shape,
                 n_via: int, n_moving: int):
        h, w = (int(s) for s in grid_shape)
        check_grid(grid_shape, options)
        self.settings, self.options, self.grid_shape = settings, options, (h, w)
        self.horizon = n = settings.horizon
        self.layout = _Layout(n, n_via, n_moving)
        sym = self._sym = _symbols(settings, self.layout, options.shooting)
        self.accel = settings.accel_limited
        self.n_dyn = sym.n_dyn
        corner_fn, vq, cost = _cost_with_corners(sym, self.layout, settings.cost, (h, w))
        derivs = _sx_derivatives(sym, vq, cost, sym.g)
        if options.solver == "fatrop":
            check_stage_hessian(derivs["full_hess"].sparsity_out(0), sym, n)
        # MX: the decision vector, the parameters (the SDF's values last) and the corner values
        # gathered from the values with a symbolic index (floor: no derivative)
        z = casadi.MX.sym("z", sym.z.numel())
        params = casadi.MX.sym("p", self.layout.size + h * w)
        p, values = params[: self.layout.size], params[self.layout.size:]
        corner_values = casadi.stop_diff(values[corner_fn(z, p)], 1)
        f = derivs["cost"](z, p, corner_values)
        g = (casadi.Function("g", [sym.z, sym.p], [sym.g])(z, p) if sym.g.numel()
             else casadi.MX(0, 1))
        lam_f, lam_g = casadi.MX.sym("lam_f"), casadi.MX.sym("lam_g", g.numel())
        # Ipopt's grad_f / hess_lag options (CasADi's fatrop interface has no such options:
        # it differentiates the MX graph f itself, which costs it most of its time, docs/ipopt.md)
        self._derivatives = {
            "grad_f": casadi.Function("grad_f", [z, params],
                                      derivs["grad"].call([z, p, corner_values])),
            "hess_lag": casadi.Function("hess_lag", [z, params, lam_f, lam_g],
                                        [derivs["hess"](z, p, corner_values, lam_f, lam_g)]),
        }
        self._control_cost = _control_cost_function(settings, self.layout, (h, w))
        self._rollout = _rollout_function(settings, self.layout)
        self._nlp = {"x": z, "p": params, "f": f, "g": g}
        self._solvers: dict[bool, casadi.Function] = {}
        self._bounds()

    def solver(self, warm: bool) -> casadi.Function:
        """The nlpsol of a cold or a warm start (Ipopt's warm-start options are fixed when it
        is built), built at the first use."""
        if warm not in self._solvers:
            opts = _solver_options(self.options, self._sym, self.horizon)
            if self.options.solver == "ipopt":
                opts.update(self._derivatives)
            if warm and self.options.solver == "ipopt":
                opts["ipopt"].update(warm_start_options(self.options))
            try:
                self._solvers[warm] = casadi.nlpsol("mpc_native", self.options.solver,
                                                    self._nlp, opts)
            except RuntimeError as exc:  # fatrop's structure detection (docs/ipopt.md)
                if self.options.solver != "fatrop":
                    raise
                reason = str(exc).strip().splitlines()[-1][:300]
                raise JaxwheelError(f"ipopt.solver=fatrop: CasADi's fatrop rejects this NLP's "
                                    f"stage structure ({reason})") from None
        return self._solvers[warm]

    @classmethod
    def for_problem(cls, settings: MPCSettings, options: IpoptSettings,
                    problem: MPCProblem) -> NativeNLP:
        return cls(settings, options, np.shape(problem.field.values),
                   int(np.shape(problem.via_poses)[0]), int(np.shape(problem.moving.radii)[0]))

    def _bounds(self) -> None:
        """Decision bounds (the input bounds on the controls) and the constant constraint
        bounds (gaps and the initial state = 0, rate limits +-step; single / multiple shooting
        add u_prev to u_0's rate row at every solve)."""
        s, n, sym = self.settings, self.horizon, self._sym
        lo, hi = np.full((n, sym.stride), -np.inf), np.full((n, sym.stride), np.inf)
        lo[:, sym.u_col:sym.u_col + 2] = [s.v_min, s.w_min]
        hi[:, sym.u_col:sym.u_col + 2] = [s.v_max, s.w_max]
        tail = np.full(self._tail, np.inf)
        self.lbx, self.ubx = np.concatenate([lo.reshape(-1), -tail]), np.concatenate(
            [hi.reshape(-1), tail])
        self.lbg, self.ubg = np.zeros(sym.g.numel()), np.zeros(sym.g.numel())
        if self.accel:
            rows = sym.rows["accel"]
            self.lbg[rows], self.ubg[rows] = -np.array([s.dv_max, s.dw_max]), [s.dv_max, s.dw_max]
        # u_0's rate row carries u_prev in its bounds (single / multiple shooting)
        self._u_prev_rows = sym.rows["accel"][0] if self.accel and sym.u_col == 0 else None

    @property
    def _tail(self) -> int:
        """Decision entries after the N stages (the stage-wise layout's last state)."""
        return int(self._sym.z.numel()) - self.horizon * self._sym.stride

    def _stages(self, z) -> np.ndarray:
        z = np.asarray(z, dtype=float).reshape(-1)
        return z[: self.horizon * self._sym.stride].reshape(self.horizon, self._sym.stride)

    def controls(self, z) -> np.ndarray:
        """(N, 2) controls of a decision vector."""
        col = self._sym.u_col
        return self._stages(z)[:, col:col + 2].copy()

    def decision(self, controls, params: np.ndarray) -> np.ndarray:
        """The decision vector of controls (N, 2) (with their rollout as the states)."""
        u = np.asarray(controls, dtype=float).reshape(self.horizon, 2)
        shooting = self.options.shooting
        if shooting == "single":
            return u.reshape(-1)
        poses = np.asarray(self._rollout(u.reshape(-1), params[: self.layout.size]))
        poses = poses.reshape(3, self.horizon).T  # poses k = 1..N
        if shooting == "multiple":
            return np.concatenate([u, poses], axis=1).reshape(-1)
        small = np.asarray(params[: self.layout.size], dtype=float).reshape(-1)
        (i0, _), (j0, _) = self.layout.offsets["x0"], self.layout.offsets["u_prev"]
        states = np.concatenate([np.vstack([small[i0:i0 + 3], poses]),
                                 np.vstack([small[j0:j0 + 2], u])], axis=1)  # s_0 .. s_N
        return np.concatenate([np.concatenate([states[:-1], u], axis=1).reshape(-1),
                               states[-1]])

    def parameters(self, problem: MPCProblem, weights: CostWeights | None = None) -> np.ndarray:
        """The parameter vector of a problem (its SDF values last)."""
        values = np.asarray(problem.field.values, dtype=float).reshape(-1)
        return np.concatenate([self._small_parameters(problem, weights), values])

    def _small_parameters(self, problem: MPCProblem, weights: CostWeights | None) -> np.ndarray:
        """The parameters except the SDF values (sizes checked against this NLP's)."""
        shape = tuple(np.shape(problem.field.values))
        if shape != self.grid_shape:
            raise ConfigError(f"native NLP built for an SDF of {self.grid_shape} cells, got "
                              f"{shape}: build one per grid shape (NativeNLP.for_problem)")
        for name, rows in (("via_poses", np.shape(problem.via_poses)),
                           ("moving.radii", np.shape(problem.moving.radii))):
            block = self.layout.blocks[name.split(".")[-1]]
            if rows[0] != block[0]:
                raise ConfigError(f"native NLP built for {block[0]} {name} rows, got {rows[0]}: "
                                  "build one per problem size (NativeNLP.for_problem)")
        weights = problem.weights if weights is None else weights
        margin = (self.settings.cost.obstacle_margin if problem.margins is None
                  else float(np.asarray(problem.margins)[0]))
        return self.layout.pack(problem, weights, margin)

    def _parameter_dm(self, problem: MPCProblem, weights: CostWeights | None) -> casadi.DM:
        """The parameters as a CasADi DM, the SDF's part converted again only when the values
        object changed (identity; converting 26k values costs ~1-5 ms a solve)."""
        small = self._small_parameters(problem, weights)
        values = problem.field.values
        if getattr(self, "_values_ref", None) is not values:
            full = np.concatenate([small, np.asarray(values, dtype=float).reshape(-1)])
            self._p_dm, self._values_ref = casadi.DM(full), values
        else:
            self._p_dm[: self.layout.size] = small
        return self._p_dm

    def cost(self, controls, problem: MPCProblem, weights: CostWeights | None = None) -> float:
        """The native objective of controls (N, 2) on a problem (float64; the rollout inside
        the expressions, whichever the shooting)."""
        u = np.asarray(controls, dtype=float).reshape(-1)
        return float(self._control_cost(u, self.parameters(problem, weights))[0])

    def gradient(self, controls, problem: MPCProblem,
                 weights: CostWeights | None = None) -> np.ndarray:
        """d cost / d controls (N, 2) (CasADi's AD of :meth:`cost`)."""
        u = np.asarray(controls, dtype=float).reshape(-1)
        grad = self._control_cost(u, self.parameters(problem, weights))[1]
        return np.asarray(grad, dtype=float).reshape(self.horizon, 2)

    def _shifted(self, warm: NativeResult) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A previous result's primal and multipliers shifted one stage (last one repeated;
        the stage-wise layout's last state and initial-state multipliers kept)."""
        tail = self._tail

        def shifted_z(z):
            z = np.asarray(z, dtype=float).reshape(-1)
            head = shift(self._stages(z)).reshape(-1)
            return np.concatenate([head, z[z.size - tail:]]) if tail else head

        lam_g = np.asarray(warm.lam_g, dtype=float).copy()
        for name in ("gap", "accel"):
            if name in self._sym.rows:
                rows = self._sym.rows[name]
                lam_g[rows] = shift(lam_g[rows])
        return shifted_z(warm.x), shifted_z(warm.lam_x), lam_g

    def _status(self, stats: dict) -> tuple[str, bool]:
        """(status, solved): Ipopt's return status; fatrop's return flag as ``fatrop_<flag>``
        (0: converged to its tol), solved when CasADi reports success."""
        if self.options.solver == "fatrop":
            return f"fatrop_{stats.get('return_status', 'unknown')}", bool(stats.get("success"))
        status = str(stats.get("return_status", "unknown"))
        return status, status in SUCCESS

    def solve(self, problem: MPCProblem, weights: CostWeights | None = None,
              warm: NativeResult | None = None, u0=None) -> NativeResult:
        """Solve one problem (see the module docstring). Initial guess: ``u0`` (N, 2) if given,
        else ``warm`` (a previous result: primal and multipliers shifted one step, Ipopt's warm
        start), else zeros. ``weights`` None: ``problem.weights``."""
        start = time.perf_counter()
        params = self._parameter_dm(problem, weights)
        args = {"p": params, "lbx": self.lbx, "ubx": self.ubx}
        if warm is not None:
            args["x0"], args["lam_x0"], args["lam_g0"] = self._shifted(warm)
        if u0 is not None:
            args["x0"] = self.decision(u0, params)
        elif warm is None:
            args["x0"] = self.decision(np.zeros((self.horizon, 2)), params)
        args["lbg"], args["ubg"] = self.lbg.copy(), self.ubg.copy()
        if self._u_prev_rows is not None:
            u_prev = np.asarray(problem.u_prev, dtype=float).reshape(2)
            args["lbg"][self._u_prev_rows] += u_prev
            args["ubg"][self._u_prev_rows] += u_prev
        solver = self.solver(warm is not None)
        sol = solver(**args)
        stats = solver.stats()
        wall = time.perf_counter() - start
        status, success = self._status(stats)
        evals = sum(v for k, v in stats.items() if k.startswith("t_wall_nlp_")
                    or k.startswith("t_wall_nlp"))
        x = np.asarray(sol["x"], dtype=float).reshape(-1)
        return NativeResult(
            controls=self.controls(x), cost=float(sol["f"]), status=status,
            success=success, iterations=int(stats.get("iter_count", -1)),
            ipopt_ms=1e3 * float(stats.get("t_wall_total", wall)), eval_ms=1e3 * float(evals),
            wall_ms=1e3 * wall, x=x, lam_x=np.asarray(sol["lam_x"], dtype=float).reshape(-1),
            lam_g=np.asarray(sol["lam_g"], dtype=float).reshape(-1))
