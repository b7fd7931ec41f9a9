"""The gradient MPC against Ipopt (and fatrop) on recorded closed-loop cycles: cold and warm.

Protocol (``crosscheck_scenario``): each seeded random scenario (:mod:`jaxwheel.control.problems`)
is driven ``cycles`` control cycles by the gradient MPC (``solve_mpc`` with its own MPCState,
the chair moved by its first command each cycle). Cycle 0 is a *cold* problem (the MPC from
``init_state``, the peers from zero controls); cycles 1.. are *warm* problems recorded in that
closed loop (the MPC warm-started by its state, each peer by its own previous solution: primal
values and multipliers shifted one step). Every problem is also solved by the main peer started
from the MPC's solution (``from_jax``): a local-optimality check of the MPC (how much Ipopt still
improves it). All costs are the float64 ``total_cost``.

Peers: ``ipopt`` (the backend of ``IpoptSettings.backend``: ``native`` =
:mod:`jaxwheel.control.ipopt_native`, ``callback`` = :mod:`jaxwheel.control.ipopt`) and, with
``fatrop=True`` where CasADi provides it, ``fatrop`` (the native NLP in its stage-wise layout).
Per peer and problem: status, iterations, ``solve_ms`` (the solver call), ``eval_ms`` (of it:
the cost and derivative evaluations: CasADi functions or JAX callbacks), ``ipopt_ms`` =
solve_ms - eval_ms (the solver's own work), ``wall_ms`` (the whole Python call).

The pass rate (``summarize``) counts only problems the peer solved (``Solve_Succeeded`` or
``Solved_To_Acceptable_Level``) and says how many those were; a problem the peer failed on is
listed with its status and never counted as a pass.
"""

from __future__ import annotations

import dataclasses
import time
from typing import NamedTuple

import jax
import numpy as np

from jaxwheel.control.ipopt import IpoptSettings, casadi, evaluate_cost, max_violation, solve_ipopt
from jaxwheel.control.ipopt_native import NativeNLP

KINDS = ("cold", "warm")


class PeerResult(NamedTuple):
    controls: np.ndarray
    status: str
    success: bool
    iterations: int
    solve_ms: float
    eval_ms: float
    wall_ms: float
    handle: object  # what the next cycle's warm start needs


class NativePeer:
    """Native CasADi NLP (Ipopt or fatrop), one per problem sizes (cached)."""

    def __init__(self, settings, options: IpoptSettings):
        self.settings, self.options, self._nlps = settings, options, {}

    def nlp(self, problem) -> NativeNLP:
        key = (np.shape(problem.field.values), np.shape(problem.via_poses)[0],
               np.shape(problem.moving.radii)[0])
        if key not in self._nlps:
            self._nlps[key] = NativeNLP.for_problem(self.settings, self.options, problem)
        return self._nlps[key]

    def solve(self, problem, warm=None, u0=None) -> PeerResult:
        r = self.nlp(problem).solve(problem, warm=warm, u0=u0)
        return PeerResult(r.controls, r.status, r.success, r.iterations, r.ipopt_ms, r.eval_ms,
                          r.wall_ms, r)


class CallbackPeer:
    """The JAX cost through Python callbacks (:func:`jaxwheel.control.ipopt.solve_ipopt`)."""

    def __init__(self, settings, options: IpoptSettings):
        self.settings, self.options = settings, options

    def solve(self, problem, warm=None, u0=None) -> PeerResult:
        start = time.perf_counter()
        r = solve_ipopt(problem, None, self.settings, u0=u0, warm=warm, options=self.options)
        wall = 1e3 * (time.perf_counter() - start)
        return PeerResult(r.controls, r.status, r.success, r.iterations, r.solve_ms,
                          r.callback_ms, wall, r)


def make_peers(settings, options: IpoptSettings, fatrop: bool) -> dict:
    """{"ipopt": the backend's peer[, "fatrop": native fatrop]}."""
    peers = {"ipopt": (NativePeer if options.backend == "native" else CallbackPeer)(
        settings, options)}
    if fatrop and casadi.has_nlpsol("fatrop"):
        peers["fatrop"] = NativePeer(settings, dataclasses.replace(
            options, backend="native", solver="fatrop", shooting="stagewise"))
    return peers


def _timed(fn, repeats: int):
    times, out = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        times.append(1e3 * (time.perf_counter() - start))
    return float(np.median(times)), out


def _peer_row(peer, problem, settings, warm, u0, jax_cost: float, repeats: int):
    runs = [peer.solve(problem, warm=warm, u0=u0) for _ in range(repeats)]
    r = runs[-1]
    cost = evaluate_cost(r.controls, problem, None, settings)
    median = lambda name: float(np.median([getattr(x, name) for x in runs]))  # noqa: E731
    row = {"status": r.status, "success": bool(r.success), "iterations": int(r.iterations),
           "cost": cost, "rel_gap": (jax_cost - cost) / abs(cost),
           "solve_ms": median("solve_ms"), "eval_ms": median("eval_ms"),
           "ipopt_ms": median("solve_ms") - median("eval_ms"), "wall_ms": median("wall_ms"),
           "max_violation": max_violation(r.controls, problem.u_prev, settings)}
    return row, r.handle


def crosscheck_scenario(scenario, make_problem, settings, peers: dict, key, cycles: int,
                        repeats: int, dt: float, index: int = 0) -> list[dict]:
    """Rows of one scenario's ``cycles`` closed-loop cycles (see the module docstring).
    ``make_problem(scenario)`` is the problem the controller builds for a scenario."""
    from jaxwheel.control.mpc import init_state, solve_mpc, status_name
    from jaxwheel.control.problems import advance

    state = init_state(settings.horizon)
    warm = dict.fromkeys(peers)
    rows = []
    for cycle in range(cycles):
        problem = make_problem(scenario)
        key_c = jax.random.fold_in(key, cycle)

        def mpc(problem=problem, state=state, key_c=key_c):
            return jax.block_until_ready(solve_mpc(problem, state, key_c, settings))

        mpc()
        jax_ms, (result, next_state) = _timed(mpc, repeats)
        controls = np.asarray(result.controls, dtype=float)
        jax_cost = evaluate_cost(controls, problem, None, settings)
        row = {"scenario": index, "cycle": cycle, "kind": KINDS[min(cycle, 1)],
               "jax_cost": jax_cost, "jax_ms": jax_ms, "jax_status": status_name(result.status),
               "jax_max_violation": max_violation(controls, problem.u_prev, settings)}
        for name, peer in peers.items():
            row[name], warm[name] = _peer_row(peer, problem, settings, warm[name], None,
                                              jax_cost, repeats)
        row["from_jax"], _ = _peer_row(peers["ipopt"], problem, settings, None, controls,
                                       jax_cost, 1)
        rows.append(row)
        scenario = advance(scenario, np.asarray(result.command, dtype=float), dt)
        state = next_state
    return rows


def _peer_summary(rows: list[dict], name: str, pass_ratio: float) -> dict:
    solved = [r for r in rows if r[name]["success"]]
    statuses: dict[str, int] = {}
    for r in rows:
        statuses[r[name]["status"]] = statuses.get(r[name]["status"], 0) + 1
    out = {"n_problems": len(rows), "n_solved": len(solved), "statuses": statuses}
    for field in ("iterations", "solve_ms", "eval_ms", "ipopt_ms", "wall_ms"):
        out[f"median_{field}"] = float(np.median([r[name][field] for r in rows]))
    if solved:
        gap = np.array([r[name]["rel_gap"] for r in solved])
        passed = [r["jax_cost"] <= pass_ratio * r[name]["cost"] + 1e-9 for r in solved]
        out.update(pass_rate=float(np.mean(passed)), median_rel_gap=float(np.median(gap)),
                   p95_rel_gap=float(np.percentile(gap, 95)))
    jax_ms = float(np.median([r["jax_ms"] for r in rows]))
    out["wall_over_jax_step"] = out["median_wall_ms"] / jax_ms
    out["solve_over_jax_step"] = out["median_solve_ms"] / jax_ms
    return out


def _from_jax_summary(rows: list[dict], pass_ratio: float) -> dict:
    """How much Ipopt started at the MPC's solution still lowers its cost (solved runs only)."""
    solved = [r for r in rows if r["from_jax"]["success"]]
    out = {"n_solved": len(solved), "n_problems": len(rows)}
    if solved:
        gain = np.array([r["from_jax"]["rel_gap"] for r in solved])  # (jax - ipopt) / ipopt
        out.update(median_improvement=float(np.median(gain)),
                   max_improvement=float(np.max(gain)),
                   locally_optimal_rate=float(np.mean(gain <= pass_ratio - 1.0 + 1e-12)))
    return out


def summarize(rows: list[dict], peers, pass_ratio: float = 1.01) -> dict:
    """Per kind (cold, warm) and peer: solved count, statuses, pass rate over the solved
    problems (jax_cost <= pass_ratio x peer cost), gaps, iterations and times; the
    local-optimality check; the MPC's step time and its largest bound violation."""
    out = {"pass_ratio": pass_ratio}
    for kind in KINDS:
        sub = [r for r in rows if r["kind"] == kind]
        if not sub:
            continue
        out[kind] = {name: _peer_summary(sub, name, pass_ratio) for name in peers}
        out[kind]["from_jax"] = _from_jax_summary(sub, pass_ratio)
        out[kind]["median_jax_ms"] = float(np.median([r["jax_ms"] for r in sub]))
    out["max_jax_violation"] = float(max(r["jax_max_violation"] for r in rows))
    return out
