"""The MPC solver: batched multi-start sampling plus unrolled L-BFGS (or Adam) refinement, one jit
boundary.

``solve_mpc(problem, mpc_state, key, settings) -> (MPCResult, MPCState)`` is compiled once per
shape and static ``settings``. One solve:

1. Candidates (all projected onto the feasible set, see below): the previous solution shifted
   one step (warm start), a reference-following sequence, braking, rotating in place both ways,
   and ``n_samples`` sampled sequences: piecewise-linear (``sample_knots`` knots) Gaussian noise
   around the warm start (half of them) and the reference follower (the other half), drawn from
   ``key``.
2. All candidates are evaluated at once as batched rollouts (the cost broadcasts over a leading
   batch axis; rollouts are cumulative sums, no sequential scan).
3. The ``n_refine`` cheapest are refined by ``n_iters`` iterations in a bounded parametrisation,
   started with |tanh z| <= ``refine_tanh_max`` (away from saturation). ``optimizer="lbfgs"``
   (default): L-BFGS directions (``optax.scale_by_lbfgs``'s, computed in the compact form of
   :mod:`jaxwheel.control.lbfgs` unless ``lbfgs_form="two_loop"``) with a parallel line search (all
   ``lbfgs_steps`` evaluated as one batch, the best kept if it lowers the cost, else the memory
   restarts: :func:`refine_line_search`, which takes any direction-producing optax
   transformation); ``"adam"``: ``optax.adam`` (:func:`refine_adam`). :func:`refine` is the
   seam, both return a :class:`RefineCarry` (docs/interfaces.md, "Swap the optimizer").
   L-BFGS ends early, at run time, once every refined candidate has stalled (lowered its cost
   by less than ``refine_tol``, relative) in two successive iterations, costs more than ``refine_prune`` (relative) above the best, or, on a
   warm start after ``refine_keep_after`` iterations, is not among the ``refine_keep`` cheapest
   (a ``lax.while_loop``; differentiated as ``lax.cond`` inside fixed-length scans, see below);
   the warm start is always among the refined candidates. The best iterate of each candidate is
   kept and the cheapest of those and of the raw candidates is the solution; its cost terms
   come from the evaluation that found it (L-BFGS: no separate evaluation, fewer cost instances
   to compile).
4. The solution's prediction and the fallback motions (brake, rotate left/right) are checked by
   :func:`jaxwheel.control.safety.check_predictions`; the status is ``ok``, ``infeasible`` (the
   solution is not safe) or ``nan`` (non-finite solution: zero command).

Bounds are held exactly by construction. Without acceleration limits u = mid + half tanh(z).
With them, the increments are bounded, du_k = du_max tanh(z_k), and
u = clip(u_prev + cumsum(du), u_min, u_max): clip is 1-Lipschitz, so the clipped sequence keeps
|u_k - u_{k-1}| <= du_max (including against the previous command) and stays in the box.

Gradients: the solve runs its iterations as a ``lax.while_loop`` and, through a custom VJP,
differentiates the very same iterations written as fixed-length scans with ``lax.cond`` (reverse
mode only, as before: ``jax.grad``/``jax.vjp``/``jax.jacrev``; forward mode is not defined).
Those scans are unrolled and differentiable, so ``jax.grad`` of
``result.cost`` (or of ``result.command``) w.r.t. ``problem.weights`` flows through every
iteration's gradient step back to the weights (Adam with ``eps_root > 0`` so that its square root
is differentiable at zero; L-BFGS's line-search pick and restarts are ``jnp.where`` selections).
The discrete choices (which candidates are refined, which iterate or trial step is best) are
piecewise constant and carry no gradient; the result is differentiable wherever those
choices do not switch (tested against finite differences).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxwheel.angles import wrap
from jaxwheel.control.config import OPTIMIZERS, ControllerConfig  # noqa: F401  (re-exported)
from jaxwheel.control.cost import (
    TERM_NAMES,
    CostSettings,
    MPCProblem,
    ObstacleField,
    cost_terms,
    cumsum,
    footprint_clearance,
    has_moving,
    moving_obstacle_cost,
    predict_states,
    total_cost,
)
from jaxwheel.control.lbfgs import scale_by_lbfgs_compact
from jaxwheel.control.safety import check_predictions

STATUS_CODES = {"ok": 0, "infeasible": 1, "nan": 2}
STATUS_NAMES = {v: k for k, v in STATUS_CODES.items()}
_ATANH_CLIP = 0.999  # |tanh(z)| kept below this when encoding, so z stays finite
_EPS_ROOT = 1e-12  # Adam's sqrt(nu + eps_root): differentiable at nu = 0


@dataclass(frozen=True)
class MPCSettings:
    """Static settings of the solver (hashable: changing one recompiles), built from the
    controller and robot configs by :meth:`from_config`. The knobs are documented, with their
    defaults and measurements, once: in :class:`~jaxwheel.control.config.SolverConfig` and
    :class:`~jaxwheel.control.config.SafetyConfig`."""

    cost: CostSettings
    horizon: int
    v_min: float
    v_max: float
    w_min: float
    w_max: float
    dv_max: float | None  # per MPC step; None = no acceleration limits
    dw_max: float | None
    n_samples: int
    n_refine: int
    n_iters: int
    learning_rate: float  # Adam only
    optimizer: str  # one of OPTIMIZERS
    lbfgs_memory: int
    lbfgs_form: str  # compact (jaxwheel.control.lbfgs) | two_loop (optax's own)
    lbfgs_steps: tuple[float, ...]  # solver.lbfgs_step_sizes: trial step sizes, in parallel
    refine_tanh_max: float
    refine_tol: float
    n_iters_warm: int | None  # lbfgs: iterations when warm-started (None: n_iters)
    refine_prune: float
    refine_keep: int
    refine_keep_after: int
    sample_std_v: float
    sample_std_w: float
    sample_knots: int
    safety_steps: int
    safety_margin: float
    safety_escape_slack: float
    goal_margin_radius: float
    goal_margin_slack: float
    refine_block: int = 5  # lbfgs: iterations per block of the differentiated (scan) form of
    # the loop (a converged solve skips the remaining blocks; any size gives the same result;
    # the run-time form is a while_loop). Not a config knob: it changes no result.

    @classmethod
    def from_config(cls, cfg: ControllerConfig, robot) -> MPCSettings:
        """The settings of a :class:`~jaxwheel.control.config.ControllerConfig` on ``robot``
        (a :class:`~jaxwheel.robot.WheelchairParams`: input bounds, accelerations, footprint)."""
        solver, safety = cfg.solver, cfg.safety
        accel = cfg.use_accel_limits
        return cls(
            cost=CostSettings.from_config(cfg, robot),
            horizon=int(cfg.horizon),
            v_min=float(robot.v_min), v_max=float(robot.v_max),
            w_min=float(robot.w_min), w_max=float(robot.w_max),
            dv_max=float(robot.a_max * cfg.dt) if accel else None,
            dw_max=float(robot.alpha_max * cfg.dt) if accel else None,
            n_samples=int(solver.n_samples),
            n_refine=int(solver.n_refine),
            n_iters=int(solver.n_iters),
            learning_rate=float(solver.learning_rate),
            optimizer=str(solver.optimizer),
            lbfgs_memory=int(solver.lbfgs_memory),
            lbfgs_form=str(solver.lbfgs_form),
            lbfgs_steps=tuple(float(a) for a in solver.lbfgs_step_sizes),
            refine_tanh_max=float(solver.refine_tanh_max),
            refine_tol=float(solver.refine_tol),
            n_iters_warm=int(solver.n_iters_warm) if solver.n_iters_warm > 0 else None,
            refine_prune=float(solver.refine_prune),
            refine_keep=int(solver.refine_keep),
            refine_keep_after=int(solver.refine_keep_after),
            sample_std_v=float(solver.sample_std_v),
            sample_std_w=float(solver.sample_std_w),
            sample_knots=int(solver.sample_knots),
            safety_steps=int(cfg.safety_steps),
            safety_margin=float(safety.margin),
            safety_escape_slack=float(safety.escape_slack),
            goal_margin_radius=float(safety.goal_margin_radius),
            goal_margin_slack=float(safety.goal_margin_slack),
        )

    @property
    def accel_limited(self) -> bool:
        return self.dv_max is not None and self.dw_max is not None

    @property
    def n_candidates(self) -> int:
        return 5 + self.n_samples


class MPCState(NamedTuple):
    """What one solve hands the next: the solution (N, 2) and whether it is valid."""

    controls: jax.Array
    valid: jax.Array


class MPCResult(NamedTuple):
    command: jax.Array  # (2,) u_0 of the solution
    controls: jax.Array  # (N, 2) solution
    states: jax.Array  # (N+1, 3) predicted poses (headings wrapped)
    cost: jax.Array  # () total cost of the solution
    terms: dict  # {term: () weighted value}
    status: jax.Array  # () int32, see STATUS_CODES
    clearance: jax.Array  # () min clearance of the prediction over the safety steps (m)
    clearance_now: jax.Array  # () clearance of the current pose (m)
    fallback_controls: jax.Array  # (3, N, 2) brake, rotate left, rotate right
    fallback_safe: jax.Array  # (3,) bool: those motions pass the safety check
    n_candidates: jax.Array  # () candidates evaluated
    iterations: jax.Array  # () refinement iterations run (lbfgs stops early once converged)


def init_state(horizon: int, dtype=jnp.float32) -> MPCState:
    """An empty warm start (the first solve starts from the reference follower)."""
    return MPCState(controls=jnp.zeros((horizon, 2), dtype), valid=jnp.asarray(False))


def status_name(code) -> str:
    return STATUS_NAMES[int(code)]


# --- bounded parametrisation --------------------------------------------------------------


def _bounds(settings: MPCSettings, dtype):
    lo = jnp.asarray([settings.v_min, settings.w_min], dtype)
    hi = jnp.asarray([settings.v_max, settings.w_max], dtype)
    return lo, hi


def _step_max(settings: MPCSettings, dtype):
    return jnp.asarray([settings.dv_max, settings.dw_max], dtype)


def project(controls: jax.Array, u_prev: jax.Array, settings: MPCSettings) -> jax.Array:
    """A feasible sequence (..., N, 2) tracking ``controls``: rate-limited from u_prev, in bounds."""
    lo, hi = _bounds(settings, controls.dtype)
    if not settings.accel_limited:
        return jnp.clip(controls, lo, hi)
    step = _step_max(settings, controls.dtype)

    def body(prev, target):
        nxt = jnp.clip(prev + jnp.clip(target - prev, -step, step), lo, hi)
        return nxt, nxt

    prev = jnp.broadcast_to(u_prev, controls.shape[:-2] + (2,))
    _, out = jax.lax.scan(body, prev, jnp.moveaxis(controls, -2, 0))
    return jnp.moveaxis(out, 0, -2)


def decode(z: jax.Array, u_prev: jax.Array, settings: MPCSettings) -> jax.Array:
    """Unconstrained z (..., N, 2) -> controls that satisfy the bounds (and rate limits)."""
    lo, hi = _bounds(settings, z.dtype)
    if not settings.accel_limited:
        # The clip only removes float rounding (mid + half * (+-1) can overshoot by 1 ulp).
        return jnp.clip(0.5 * (lo + hi) + 0.5 * (hi - lo) * jnp.tanh(z), lo, hi)
    step = _step_max(settings, z.dtype)
    increments = jnp.swapaxes(step * jnp.tanh(z), -1, -2)  # (..., 2, N): cumsum over time
    return jnp.clip(u_prev + jnp.swapaxes(cumsum(increments), -1, -2), lo, hi)


def encode(controls: jax.Array, u_prev: jax.Array, settings: MPCSettings,
           tanh_max: float = _ATANH_CLIP) -> jax.Array:
    """Inverse of :func:`decode` for feasible controls (|tanh z| clipped to ``tanh_max``)."""
    lo, hi = _bounds(settings, controls.dtype)
    if not settings.accel_limited:
        unit = (controls - 0.5 * (lo + hi)) / (0.5 * (hi - lo))
    else:
        prev = jnp.broadcast_to(u_prev, controls.shape[:-2] + (1, 2))
        unit = jnp.diff(jnp.concatenate([prev, controls], -2), axis=-2) / _step_max(
            settings, controls.dtype
        )
    return jnp.arctanh(jnp.clip(unit, -tanh_max, tanh_max))


# --- candidates ---------------------------------------------------------------------------


def reference_controls(reference: jax.Array, dt: float) -> jax.Array:
    """Controls (N, 2) that move along the reference poses (N+1, 3) (forward speed, turn rate)."""
    delta = jnp.diff(reference, axis=0)
    heading = reference[:-1, 2]
    v = (delta[:, 0] * jnp.cos(heading) + delta[:, 1] * jnp.sin(heading)) / dt
    w = wrap(delta[:, 2]) / dt
    return jnp.stack([v, w], axis=-1)


def _knot_matrix(horizon: int, knots: int) -> np.ndarray:
    """(N, knots) weights of piecewise-linear interpolation between evenly spaced knots."""
    pos = np.linspace(0.0, knots - 1.0, horizon)
    eye = np.eye(knots)
    return np.stack([np.interp(pos, np.arange(knots), eye[j]) for j in range(knots)], axis=-1)


def candidates(problem: MPCProblem, state: MPCState, key: jax.Array, settings: MPCSettings):
    """All candidate sequences (5 + n_samples, N, 2), projected; fallbacks are rows 2..4."""
    dtype = problem.x0.dtype
    n = settings.horizon
    follow = reference_controls(problem.reference, settings.cost.dt).astype(dtype)
    shifted = jnp.concatenate([state.controls[1:], state.controls[-1:]], axis=0)
    warm = jnp.where(state.valid, shifted, follow)
    zeros = jnp.zeros((n, 2), dtype)
    left = zeros.at[:, 1].set(settings.w_max)
    right = zeros.at[:, 1].set(settings.w_min)
    fixed = jnp.stack([warm, follow, zeros, left, right])
    if settings.n_samples > 0:
        basis = jnp.asarray(_knot_matrix(n, settings.sample_knots), dtype)
        std = jnp.asarray([settings.sample_std_v, settings.sample_std_w], dtype)
        noise = jax.random.normal(key, (settings.n_samples, settings.sample_knots, 2), dtype)
        noise = jnp.einsum("nk,bkc->bnc", basis, noise * std)
        around_warm = jnp.arange(settings.n_samples) % 2 == 0
        centre = jnp.where(around_warm[:, None, None], warm, follow)
        fixed = jnp.concatenate([fixed, centre + noise], axis=0)
    return project(fixed, problem.u_prev, settings)


# --- the solve ----------------------------------------------------------------------------


def goal_margins(x0: jax.Array, goal: jax.Array, field: ObstacleField,
                 settings: MPCSettings) -> jax.Array:
    """(2,) obstacle and safety margins for :attr:`MPCProblem.margins`.

    A goal the user placed closer to obstacles than the margins (a narrow bay, or walls the
    mapper drew a cell thick) could never be reached: within ``goal_margin_radius`` of the goal
    both margins are capped at the goal pose's own footprint clearance minus
    ``goal_margin_slack`` (never below 0, so a prediction still may not touch an obstacle).
    """
    obstacle = jnp.asarray(settings.cost.obstacle_margin, field.values.dtype)
    safety = jnp.asarray(settings.safety_margin, field.values.dtype)
    clearance = jnp.min(footprint_clearance(field, goal, settings.cost))
    cap = jnp.maximum(clearance - settings.goal_margin_slack, 0.0)
    near = jnp.sum(jnp.square(x0[:2] - goal[:2])) <= settings.goal_margin_radius ** 2
    return jnp.stack([jnp.where(near, jnp.minimum(obstacle, cap), obstacle),
                      jnp.where(near, jnp.minimum(safety, cap), safety)])


def _finite_cost(c):
    return jnp.where(jnp.isfinite(c), c, jnp.inf)


def _stacked_terms(controls, problem: MPCProblem, settings: MPCSettings, include_moving=True):
    """Weighted terms (..., T) in TERM_NAMES order and their finite total (...)."""
    terms = cost_terms(controls, problem, problem.weights, settings.cost, include_moving)
    stacked = jnp.stack([terms[k] for k in TERM_NAMES], axis=-1)
    return stacked, _finite_cost(sum(terms.values()))


# --- refinement ---------------------------------------------------------------------------
#
# The seam: ``refine`` picks a refiner by ``settings.optimizer``. "lbfgs" (and any name added to
# DIRECTIONS) runs ``refine_line_search`` around an optax GradientTransformation whose update is
# a descent direction; "adam" runs ``refine_adam``. Both return a RefineCarry holding each
# candidate's best iterate; docs/interfaces.md has the recipe for another direction.


class RefineCarry(NamedTuple):
    """The line search's loop state, and what every refiner returns (then: the best iterates)."""

    z: jax.Array  # (R, 2N) flat iterates inside the line search; returned as (R, N, 2)
    cost: jax.Array  # (R,) their finite cost (inf before the first evaluation)
    terms: jax.Array  # (R, T) their weighted terms in TERM_NAMES order (NaN until evaluated)
    opt_state: object  # the transformation's state, batched over R
    stalls: jax.Array  # (R,) int32 successive iterations without a refine_tol decrease
    count: jax.Array  # () int32 iterations run


def _plus_moving(problem: MPCProblem, static, moving):
    """z -> static(z) + moving(z) (pytrees, leaf by leaf), the moving discs' part in a lax.cond
    of its own that runs only when a disc is present: one cond per gradient and no residuals
    (a cond inside the differentiated cost costs two conds and their residuals, ~20 us per
    iteration, measured). Each refiner passes its own parts: L-BFGS needs no value."""

    def split(z):
        s = static(z)
        return jax.lax.cond(has_moving(problem), lambda z: jax.tree.map(jnp.add, s, moving(z)),
                            lambda z: s, z)

    return split


def lbfgs_direction(settings: MPCSettings):
    """optax.scale_by_lbfgs's direction, in the compact form of :mod:`jaxwheel.control.lbfgs`
    unless ``lbfgs_form="two_loop"`` (the same direction, compact in fewer XLA kernels)."""
    if settings.lbfgs_form == "compact":
        return scale_by_lbfgs_compact(memory_size=settings.lbfgs_memory)
    import optax  # (here: optax's import takes ~0.12 s of the deployed bridge's start-up)

    return optax.scale_by_lbfgs(memory_size=settings.lbfgs_memory)


# optimizer name -> (settings -> optax GradientTransformation): the directions refine_line_search
# runs with (the name must also be in jaxwheel.control.config.OPTIMIZERS).
DIRECTIONS = {"lbfgs": lbfgs_direction}


def refine(z0, problem: MPCProblem, settings: MPCSettings, warm=False) -> RefineCarry:
    """The ``n_refine`` starts z0 (R, N, 2) refined by ``settings.optimizer`` (none when
    ``n_iters`` is 0); ``warm``: the solve is warm-started (see refine_keep)."""
    if settings.n_iters == 0:
        terms, cost = _stacked_terms(decode(z0, problem.u_prev, settings), problem, settings)
        zeros = jnp.zeros(z0.shape[:1], jnp.int32)
        return RefineCarry(z0, cost, terms, (), zeros, jnp.asarray(0, jnp.int32))
    if settings.optimizer == "adam":
        return refine_adam(z0, problem, settings)
    direction = DIRECTIONS[settings.optimizer](settings)
    return refine_line_search(z0, problem, settings, direction, settings.lbfgs_steps, warm)


def refine_adam(z0, problem: MPCProblem, settings: MPCSettings) -> RefineCarry:
    """``n_iters`` unrolled steps of optax.adam (``learning_rate``, every step taken) on z0
    (R, N, 2); returns each candidate's best iterate, its cost and terms (one evaluation after
    the loop), Adam's state, zero stalls and ``count = n_iters``. ``eps_root > 0`` keeps Adam's
    square root differentiable at zero (the gradient through the solve)."""
    import optax  # (here: the deployed bridge loads this module but never traces a solve)

    optimizer = optax.adam(settings.learning_rate, eps_root=_EPS_ROOT)

    def controls(z):
        return decode(z, problem.u_prev, settings)

    def static_cost(z):
        terms = cost_terms(controls(z), problem, problem.weights, settings.cost,
                           include_moving=False)
        c = sum(terms.values())
        return jnp.sum(c), c

    def moving_cost(z):
        c = moving_obstacle_cost(controls(z), problem, problem.weights, settings.cost)
        return jnp.sum(c), c

    def costs_and_grad(cost):  # z -> (costs (R,), gradient of their sum)
        value_and_grad = jax.value_and_grad(cost, has_aux=True)

        def f(z):
            (_, c), g = value_and_grad(z)
            return c, g

        return f

    value_and_grad = _plus_moving(problem, costs_and_grad(static_cost),
                                  costs_and_grad(moving_cost))

    def body(carry, _):
        z, opt_state, best_z, best_c = carry
        c, g = value_and_grad(z)
        c = _finite_cost(c)
        better = c < best_c
        best_z = jnp.where(better[:, None, None], z, best_z)
        best_c = jnp.where(better, c, best_c)
        g = jnp.where(jnp.isfinite(g), g, 0.0)
        updates, opt_state = optimizer.update(g, opt_state, z)
        return (optax.apply_updates(z, updates), opt_state, best_z, best_c), None

    inf = jnp.full(z0.shape[:1], jnp.inf, z0.dtype)
    carry = (z0, optimizer.init(z0), z0, inf)
    (z, opt_state, best_z, best_c), _ = jax.lax.scan(body, carry, None, length=settings.n_iters)
    c = _finite_cost(total_cost(controls(z), problem, problem.weights, settings.cost))
    best_z = jnp.where((c < best_c)[:, None, None], z, best_z)
    terms, cost = _stacked_terms(controls(best_z), problem, settings)
    zeros = jnp.zeros(z0.shape[:1], jnp.int32)
    return RefineCarry(best_z, cost, terms, opt_state, zeros,
                       jnp.asarray(settings.n_iters, jnp.int32))


def refine_line_search(z0, problem: MPCProblem, settings: MPCSettings, direction, steps,
                       warm=False) -> RefineCarry:
    """Up to ``n_iters`` iterations on z0 (R, N, 2), each candidate on its own: ``direction``
    (an optax GradientTransformation, per candidate under vmap, whose update d at the gradient
    is a descent direction) and a parallel line search (the cost at z - a d for every a in
    ``steps`` evaluated as one batch, the best taken if it lowers the cost, else the
    transformation's state restarts; a fixed amount of work: jit-able and differentiable, the
    step choice is piecewise constant). Stops early once converged (:func:`_converged`).
    Returns the best z (R, N, 2), its cost and weighted terms, and the iterations run.

    The current point is trial step 0, so z0's cost comes from the first iteration's trials, and
    the terms of every accepted point from its trial evaluation: the compiled loop holds one
    gradient and one batched cost, and nothing outside it evaluates the cost again (each cost
    instance in the program adds ~0.5-1 s of XLA compile time, measured).
    """
    # Step 0 (the current point) is a trial too: in the first iteration it evaluates z0 (whose
    # cost starts unknown); later it only wins when no step lowers the cost (not accepted).
    alphas = np.asarray((0.0, *steps), z0.dtype)  # (numpy: no tracer in loops)
    shape = z0.shape

    # Run the while_loop, differentiate the scans: the while_loop's carry is updated in place,
    # where every lax.cond copies its 6-part carry (~0.1 ms of a 2.3 ms solve and 0.45 ms of its
    # p99, measured); its iterations are the same ones (tested). ``problem`` and ``warm`` are
    # arguments of the loops, not closed over, for the custom VJP.
    def loops(problem, warm):
        iteration = _line_search_iteration(problem, settings, direction, alphas, shape)
        return _while_and_scans(iteration, _converged(settings, warm), settings)

    @jax.custom_vjp
    def run(carry, problem, warm):
        return loops(problem, warm)[0](carry)

    def run_fwd(carry, problem, warm):
        return jax.vjp(lambda c, p, w: loops(p, w)[1](c), carry, problem, warm)

    def run_bwd(vjp, cotangent):
        return vjp(cotangent)

    run.defvjp(run_fwd, run_bwd)

    r = shape[0]
    flat0 = z0.reshape(r, -1)
    # NaN terms until a trial is accepted: a candidate with no finite trial has a NaN cost.
    carry = RefineCarry(flat0, jnp.full((r,), jnp.inf, z0.dtype),
                        jnp.full((r, len(TERM_NAMES)), jnp.nan, z0.dtype),
                        jax.vmap(direction.init)(flat0), jnp.zeros((r,), jnp.int32),
                        jnp.asarray(0, jnp.int32))
    carry = run(carry, problem, jnp.asarray(warm))
    return carry._replace(z=carry.z.reshape(shape))


def _line_search_iteration(problem: MPCProblem, settings: MPCSettings, direction, alphas,
                           shape):
    """RefineCarry -> RefineCarry: one iteration of :func:`refine_line_search` on flat z."""

    def controls_of(flat):  # (..., 2N) -> (..., N, 2)
        return decode(flat.reshape(flat.shape[:-1] + shape[1:]), problem.u_prev, settings)

    def trial_terms(flat, include_moving=True):  # (..., 2N) -> (..., T), (...)
        return _stacked_terms(controls_of(flat), problem, settings, include_moving)

    grad = _plus_moving(
        problem, jax.grad(lambda f: jnp.sum(trial_terms(f, include_moving=False)[1])),
        jax.grad(lambda f: jnp.sum(
            moving_obstacle_cost(controls_of(f), problem, problem.weights, settings.cost))))
    tol = settings.refine_tol

    def iteration(carry: RefineCarry) -> RefineCarry:
        z, c = carry.z, carry.cost
        g = grad(z)
        g = jnp.where(jnp.isfinite(g), g, 0.0)
        d, opt_state = jax.vmap(direction.update)(g, carry.opt_state, z)
        # Non-convex cost: fall back to the gradient when the direction is not descending.
        descent = jnp.sum(d * g, -1) > 0
        d = jnp.where(descent[:, None] & jnp.all(jnp.isfinite(d), -1, keepdims=True), d,
                      g * jax.lax.rsqrt(jnp.sum(g * g, -1, keepdims=True) + 1e-12))
        trials = z[:, None, :] - alphas[None, :, None] * d[:, None, :]  # (R, K, 2N)
        t_terms, trial_c = trial_terms(trials)
        pick = jnp.argmin(trial_c, axis=1)
        best_trial = jnp.take_along_axis(trials, pick[:, None, None], 1)[:, 0]
        best_terms = jnp.take_along_axis(t_terms, pick[:, None, None], 1)[:, 0]
        best_c = jnp.take_along_axis(trial_c, pick[:, None], 1)[:, 0]
        accept = best_c < c
        # A candidate stalls when an iteration lowers its cost by less than tol (relative).
        progress = accept & (best_c < c - tol * jnp.maximum(jnp.abs(c), 1.0))
        stalls = jnp.where(progress, 0, carry.stalls + 1)
        z = jnp.where(accept[:, None], best_trial, z)
        terms = jnp.where(accept[:, None], best_terms, carry.terms)
        c = jnp.where(accept, best_c, c)
        # No trial step helped (a kink of the clip, or stale curvature): restart the memory.
        fresh = jax.vmap(direction.init)(z)
        opt_state = jax.tree.map(
            lambda a, b: jnp.where(accept.reshape((-1,) + (1,) * (a.ndim - 1)), a, b),
            opt_state, fresh)
        return RefineCarry(z, c, terms, opt_state, stalls, carry.count + 1)

    return iteration


def _converged(settings: MPCSettings, warm):
    """RefineCarry -> () bool: every candidate stalled twice in a row (i.e. also after a memory
    restart), or ``n_iters`` (``n_iters_warm`` on a warm start) iterations ran. Candidates far
    above the best (``refine_prune``) rarely overtake it: they need not stall; nor, on a warm
    start, those outside the ``refine_keep`` cheapest after ``refine_keep_after`` iterations
    (the multi-start's cold candidates, which converge slowly and rarely win)."""

    def converged(carry: RefineCarry):
        c = carry.cost
        dominated = c > jnp.min(c) + settings.refine_prune * jnp.abs(jnp.min(c))
        if 0 < settings.refine_keep < c.shape[0]:
            rank = jnp.argsort(jnp.argsort(c))
            dominated = dominated | (warm & (carry.count >= settings.refine_keep_after)
                                     & (rank >= settings.refine_keep))
        done = jnp.all((carry.stalls >= 2) | dominated) | (carry.count >= settings.n_iters)
        if settings.n_iters_warm is not None:  # a warm start needs few iterations (see config)
            done = done | (warm & (carry.count >= settings.n_iters_warm))
        return done

    return converged


def _while_and_scans(iteration, converged, settings: MPCSettings):
    """(run_while, run_scan): the iterations until ``converged`` as a lax.while_loop (run time)
    and as the reverse-differentiable form, lax.cond inside fixed-length scans, which skips the
    iterations after convergence at run time. The scan runs in blocks (a scan of blocks of
    ``refine_block`` iterations) so that a solve that converged skips whole blocks: a skipped
    iteration still costs ~11 us (measured). Any block size gives the same iterations."""
    block = max(1, min(settings.refine_block, settings.n_iters))
    n_blocks = -(-settings.n_iters // block)

    def step(carry, _):
        return jax.lax.cond(converged(carry), lambda k: k, iteration, carry), None

    def run_block(carry):
        return jax.lax.scan(step, carry, None, length=block)[0]

    def block_step(carry, _):
        return jax.lax.cond(converged(carry), lambda k: k, run_block, carry), None

    def run_scan(carry):
        return jax.lax.scan(block_step, carry, None, length=n_blocks)[0]

    def run_while(carry):
        return jax.lax.while_loop(lambda k: ~converged(k), iteration, carry)

    return run_while, run_scan


def _solve(problem: MPCProblem, state: MPCState, key: jax.Array, settings: MPCSettings):
    cands = candidates(problem, state, key, settings)
    cand_terms, costs = _stacked_terms(cands, problem, settings)
    n_refine = min(settings.n_refine, cands.shape[0])
    # The warm start (row 0) is always refined, the cheapest others fill the remaining slots: it
    # is where a receding-horizon solver (and Ipopt in the cross-check) starts.
    # Without a valid warm start row 0 is the reference follower, row 1 a copy of it: the copy
    # takes no slot.
    rank = (-costs).at[0].set(jnp.inf)
    rank = rank.at[1].set(jnp.where(state.valid, rank[1], -jnp.inf))
    _, top = jax.lax.top_k(rank, n_refine)
    # Start the refinement away from tanh saturation: projected candidates often sit on the rate
    # limits (|tanh z| -> 1), where the gradient vanishes and L-BFGS stalls (measured: 95 % vs
    # 50 % of cross-check problems within 1 % of Ipopt). The raw candidates stay in the pool.
    z0 = encode(cands[top], problem.u_prev, settings, settings.refine_tanh_max)
    best = refine(z0, problem, settings, warm=state.valid)
    # The decoded refined sequences vs the raw candidates (encode clips tanh at 0.999).
    pool = jnp.concatenate([decode(best.z, problem.u_prev, settings), cands[top]], axis=0)
    pool_cost = jnp.concatenate([best.cost, costs[top]])
    pool_terms = jnp.concatenate([best.terms, cand_terms[top]])
    pick = jnp.argmin(pool_cost)
    controls = pool[pick]
    terms = dict(zip(TERM_NAMES, pool_terms[pick], strict=True))
    result = judge(problem, controls, terms, cands[2:5], settings,
                   jnp.asarray(cands.shape[0], jnp.int32), best.count)
    return result, MPCState(controls=result.controls, valid=result.status != STATUS_CODES["nan"])


def judge(problem: MPCProblem, controls, terms: dict, fallback, settings: MPCSettings,
          n_candidates, iterations) -> MPCResult:
    """A solution (N, 2) with its weighted ``terms`` as an :class:`MPCResult`: its prediction,
    the safety layer's verdict (status ``ok`` / ``infeasible`` / ``nan``) and that of the
    ``fallback`` motions (3, N, 2: brake, rotate left, rotate right). The gradient solve's last
    step, and what ``controller=ipopt_mpc`` does with Ipopt's solution."""
    cost = sum(terms.values())
    cost_settings = settings.cost
    motions = jnp.concatenate([controls[None], fallback], axis=0)
    states = predict_states(problem.x0, motions, cost_settings.dt)
    safe, clearance, now = check_predictions(
        problem.field,
        problem.moving,
        states,
        cost_settings,
        settings.safety_steps,
        settings.safety_margin if problem.margins is None else problem.margins[1],
        settings.safety_escape_slack,
    )
    finite = jnp.all(jnp.isfinite(controls)) & jnp.isfinite(cost) & jnp.all(jnp.isfinite(states))
    status = jnp.where(
        finite, jnp.where(safe[0], STATUS_CODES["ok"], STATUS_CODES["infeasible"]),
        STATUS_CODES["nan"],
    ).astype(jnp.int32)
    controls = jnp.where(finite, controls, 0.0)
    pred = states[0].at[:, 2].set(wrap(states[0, :, 2]))
    return MPCResult(
        command=controls[0],
        controls=controls,
        states=pred,
        cost=cost,
        terms=terms,
        status=status,
        clearance=clearance[0],
        clearance_now=now[0],
        fallback_controls=fallback,
        fallback_safe=safe[1:],
        n_candidates=n_candidates,
        iterations=iterations,
    )


_solve_jit = jax.jit(_solve, static_argnames=("settings",))


def solve_mpc(problem: MPCProblem, mpc_state: MPCState, key: jax.Array, settings: MPCSettings):
    """Solve one MPC problem -> ``(MPCResult, MPCState)``; ``settings`` is static (one compile
    per shape and settings). See the module docstring for the algorithm and gradient flow."""
    return _solve_jit(problem, mpc_state, key, settings=settings)
