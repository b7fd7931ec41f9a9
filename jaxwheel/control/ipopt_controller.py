"""``controller=ipopt_mpc``: the paper's controller in the closed loop, Ipopt solving the MPC's
NLP (eq. 4-5, or our cost: ``controller/cost``) every cycle.

Everything but the solver is :class:`~jaxwheel.control.controller.SlerpMPCController`'s: the
reference, the via points, the cycle's :class:`~jaxwheel.control.cost.MPCProblem` (the same
:func:`~jaxwheel.control.problem.build_problem`), the safety layer's verdict on the solution
(:func:`jaxwheel.control.mpc.judge`) and the shared
:class:`~jaxwheel.control.supervisor.Supervisor` (arrival, braking, rotate-in-place recovery,
safe stop). One cycle:

1. the problem (float32, as the gradient solver gets it);
2. one Ipopt solve (``ipopt.backend``: native CasADi expressions, or the JAX cost through
   callbacks), warm-started from the previous cycle's solution and multipliers shifted one
   step; without a warm start from ``ipopt.cold_start``; Ipopt stops at ``ipopt.time_limit_s``;
3. a solve that Ipopt did not report solved, or that took longer than ``time_limit_s`` (late),
   fails the cycle exactly as an unsafe MPC solution does (brake / recover / safe stop) and
   drops the warm start; a solved one goes through the same safety check as ours.

``solve_log`` keeps one :class:`SolveRecord` per solve (across goals; the caller clears it):
the closed-loop tables' solve-time percentiles and statuses (:func:`solve_stats`).
"""

from __future__ import annotations

import dataclasses
import time
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxwheel.control.controller import (
    SlerpMPCController,
    _build_problem,
    register_controller,
)
from jaxwheel.control.cost import TERM_NAMES, cost_terms
from jaxwheel.control.ipopt_config import IpoptMPCConfig
from jaxwheel.control.mpc import MPCSettings, judge, project, reference_controls
from jaxwheel.errors import ConfigError, JaxwheelError
from jaxwheel.robot import WheelchairParams

SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


class SolveRecord(NamedTuple):
    """One cycle's Ipopt solve."""

    status: str  # Ipopt's return status
    ok: bool  # solved (SUCCESS) and within the time limit
    iterations: int
    ipopt_ms: float  # inside the solver call (wall)
    wall_ms: float  # the whole solve (parameters, warm start, solver)
    cpu_ms: float  # the whole solve, this thread's CPU time
    warm: bool  # warm-started from the previous cycle


class _Solved(NamedTuple):
    """What a backend returns: the solution and what the next warm start needs (``state``)."""

    controls: np.ndarray  # (N, 2) float64
    status: str
    iterations: int
    ipopt_ms: float
    wall_ms: float
    state: object  # the backend's own result (its warm start)


def ipopt_options(cfg: IpoptMPCConfig):
    """The :class:`jaxwheel.control.ipopt.IpoptSettings` of the ``ipopt`` section."""
    from jaxwheel.control.ipopt import IpoptSettings

    c = cfg.ipopt
    wanted = dict(tol=c.tol, acceptable_tol=c.acceptable_tol, acceptable_iter=c.acceptable_iter,
                  max_iter=c.max_iter, warm_mu_init=c.warm_mu_init,
                  max_wall_time=c.time_limit_s if c.time_clock == "wall" else 0.0, backend=c.backend, shooting=c.shooting,
                  max_grid_cells=c.max_grid_cells)
    known = {f.name for f in dataclasses.fields(IpoptSettings)}
    return IpoptSettings(**{k: v for k, v in wanted.items() if k in known})


class NativeBackend:
    """The native CasADi NLP (:mod:`jaxwheel.control.ipopt_native`), one per problem shape."""

    def __init__(self, settings: MPCSettings, options):
        from jaxwheel.control import ipopt_native

        self._native = ipopt_native
        self.settings, self.options = settings, options
        self._nlps: dict[tuple, object] = {}

    def check_grid(self, shape) -> None:
        self._native.check_grid(shape, self.options)

    def _nlp(self, problem):
        key = (np.shape(problem.field.values), np.shape(problem.via_poses)[0],
               np.shape(problem.moving.radii)[0])
        if key not in self._nlps:
            self._nlps[key] = self._native.NativeNLP.for_problem(self.settings, self.options,
                                                                 problem)
        return self._nlps[key]

    def solve(self, problem, warm, u0) -> _Solved:
        r = self._nlp(problem).solve(problem, warm=warm, u0=u0)
        return _Solved(np.asarray(r.controls, float), str(r.status), int(r.iterations),
                       float(r.ipopt_ms), float(r.wall_ms), r)


class CallbackBackend:
    """The JAX cost through CasADi callbacks (:func:`jaxwheel.control.ipopt.solve_ipopt`)."""

    def __init__(self, settings: MPCSettings, options):
        from jaxwheel.control import ipopt

        self._ipopt = ipopt
        self.settings, self.options = settings, options

    def check_grid(self, shape) -> None:
        """(No interpolant: the callbacks read the JAX field of any size.)"""

    def solve(self, problem, warm, u0) -> _Solved:
        start = time.perf_counter()
        r = self._ipopt.solve_ipopt(problem, None, self.settings, u0=u0, warm=warm,
                                    options=self.options)
        return _Solved(r.controls, r.status, r.iterations, r.solve_ms,
                       1e3 * (time.perf_counter() - start), r)


BACKENDS = {"native": NativeBackend, "callback": CallbackBackend}


def solve_stats(log: list[SolveRecord], percentiles=(50, 90, 99)) -> dict:
    """Counts and time percentiles (ms) of solves: ``cpu_ms`` / ``wall_ms`` / ``iterations``
    ``{p50, p90, p99, max}``, ``failed`` (not solved or late), ``late`` (solved, too slow),
    ``statuses`` ({status: count})."""
    if not log:
        return {"solves": 0}
    out: dict = {"solves": len(log), "failed": sum(not r.ok for r in log),
                 "late": sum(r.status in SUCCESS and not r.ok for r in log),
                 "warm": sum(r.warm for r in log)}
    for key in ("cpu_ms", "wall_ms", "iterations"):
        x = np.array([getattr(r, key) for r in log], float)
        out[key] = {**{f"p{p}": float(np.percentile(x, p)) for p in percentiles},
                    "max": float(np.max(x))}
    statuses: dict[str, int] = {}
    for r in log:
        statuses[r.status] = statuses.get(r.status, 0) + 1
    out["statuses"] = statuses
    return out


@partial(jax.jit, static_argnames=("settings",))
def judge_step(problem, controls, *, settings: MPCSettings):
    """The outputs :func:`~jaxwheel.control.controller.controller_step` returns, for a given
    solution (N, 2): its weighted terms, prediction and the safety layer's verdict
    (:func:`~jaxwheel.control.mpc.judge`), with the same braking / rotating fallback motions."""
    dtype = problem.x0.dtype
    controls = controls.astype(dtype)
    terms = cost_terms(controls, problem, problem.weights, settings.cost)
    zeros = jnp.zeros((settings.horizon, 2), dtype)
    fallback = project(jnp.stack([zeros, zeros.at[:, 1].set(settings.w_max),
                                  zeros.at[:, 1].set(settings.w_min)]), problem.u_prev, settings)
    none = jnp.zeros((), jnp.int32)
    result = judge(problem, controls, terms, fallback, settings, none, none)
    scalars = jnp.stack([
        result.status.astype(result.cost.dtype), result.clearance, result.clearance_now,
        result.cost, problem.margins[1].astype(result.cost.dtype),
    ])
    return (result.command, result.states, jnp.stack([result.terms[k] for k in TERM_NAMES]),
            scalars, result.fallback_controls[:, 0], result.fallback_safe, problem.via_poses)


@partial(jax.jit, static_argnames=("settings",))
def follow_controls(problem, *, settings: MPCSettings):
    """The cold start ``follow``: the controls along the reference, projected into the bounds."""
    follow = reference_controls(problem.reference, settings.cost.dt).astype(problem.x0.dtype)
    return project(follow, problem.u_prev, settings)


class IpoptMPCController(SlerpMPCController):
    """The MPC controller with Ipopt as its solver (see the module docstring)."""

    name = "ipopt_mpc"

    def __init__(self, cfg: IpoptMPCConfig, robot: WheelchairParams, dt: float | None = None):
        if not isinstance(cfg, IpoptMPCConfig):
            raise ConfigError(f"controller: ipopt_mpc needs an IpoptMPCConfig, got "
                              f"{type(cfg).__name__}")
        self.solve_log: list[SolveRecord] = []
        super().__init__(cfg, robot, dt)
        self.ipopt_cfg = cfg.ipopt
        self.backend = BACKENDS[cfg.ipopt.backend](self.settings, ipopt_options(cfg))
        self.step_fn = self._ipopt_step

    # --- state ----------------------------------------------------------------------------

    def _reset_step(self) -> None:
        super()._reset_step()
        self._warm = None  # the previous solve's result (None: cold start)
        self._last: SolveRecord | None = None

    def _on_brake(self, outputs: dict) -> None:
        super()._on_brake(outputs)
        self._warm = None

    def _on_stop(self) -> None:
        super()._on_stop()
        self._warm = None

    def _pack(self, sdf):
        self.backend.check_grid(np.shape(sdf.values))  # the interpolant's limit, at start-up
        return super()._pack(sdf)

    # --- the step -------------------------------------------------------------------------

    def _ipopt_step(self, x0, u_prev, reference, goal, field, lo, hi, moving, weights,
                    mpc_state, key, cycle):
        """``controller_step``'s signature and outputs, solved by Ipopt."""
        problem = _build_problem(x0, u_prev, reference, goal, field, lo, hi, moving, weights,
                                 **self.step_static)
        warm = self._warm
        u0 = None
        if warm is None and self.ipopt_cfg.cold_start == "follow":
            u0 = np.asarray(follow_controls(problem, settings=self.settings), float)
        cpu_start = time.thread_time()
        try:
            solved = self.backend.solve(problem, warm, u0)
        except (ValueError, RuntimeError) as exc:  # CasADi's evaluation errors: a failed solve
            solved = _Solved(np.zeros((self.cfg.horizon, 2)), f"error: {exc}", 0, 0.0, 0.0, None)
        cpu_ms = 1e3 * (time.thread_time() - cpu_start)
        taken = cpu_ms if self.ipopt_cfg.time_clock == "cpu" else solved.wall_ms
        ok = solved.status in SUCCESS and taken <= 1e3 * self.ipopt_cfg.time_limit_s
        self._last = SolveRecord(solved.status, ok, solved.iterations, solved.ipopt_ms,
                                 solved.wall_ms, cpu_ms, warm is not None)
        self.solve_log.append(self._last)
        self._warm = solved.state if ok else None
        out = judge_step(problem, jnp.asarray(solved.controls, jnp.float32),
                         settings=self.settings)
        return out, mpc_state

    def _control(self, inp, pose, goal, field):
        """Our step's outcome, failed when Ipopt did not solve in time (the same brake /
        recovery / safe-stop path as an unsafe solution)."""
        step = super()._control(inp, pose, goal, field)
        last = self._last
        if step.nan or last is None or last.ok:
            return step
        clock = self.ipopt_cfg.time_clock
        taken = last.cpu_ms if clock == "cpu" else last.wall_ms
        late = "" if last.status not in SUCCESS else (
            f", late: {taken:.0f} ms {clock} > {1e3 * self.ipopt_cfg.time_limit_s:.0f} ms")
        return dataclasses.replace(
            step, ok=False,
            message=f"ipopt: {last.status} after {last.iterations} iterations{late}")


@register_controller("ipopt_mpc")
def _make_ipopt_mpc(cfg, robot: WheelchairParams, dt: float):
    try:
        return IpoptMPCController(cfg, robot, dt)
    except ImportError as exc:  # the ipopt extra (CasADi) is not installed
        raise JaxwheelError(f"controller=ipopt_mpc needs CasADi: pip install "
                            f"'jaxwheel[ipopt]' ({exc})") from None
