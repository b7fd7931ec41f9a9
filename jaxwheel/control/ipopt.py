"""The MPC's NLP solved by Ipopt through CasADi (the paper's solver): the cross-check reference.

The *identical* NLP as :func:`jaxwheel.control.mpc.solve_mpc`: the decision variables are the
controls u (N, 2) (flattened row-major, ``[v_0, w_0, v_1, w_1, ...]``), the objective is the very
JAX function the gradient solver minimises (:func:`jaxwheel.control.cost.total_cost`; there is no
second implementation of the cost), the input bounds of ``MPCSettings`` are Ipopt variable
bounds, and when the MPC enforces acceleration limits they are the linear constraints
``|u_k - u_{k-1}| <= (dv_max, dw_max)`` with ``u_{-1} = problem.u_prev``.

The JAX cost enters CasADi as a ``casadi.Callback`` whose Jacobian is another callback (the JAX
gradient) whose Jacobian is a third (``jax.hessian``): Ipopt gets exact first and second
derivatives (``hessian="exact"``) or builds an L-BFGS approximation from the gradients
(``hessian="limited-memory"``). The JAX functions are jit-compiled once per shape (and per
``CostSettings`` / precision); the CasADi solvers are built once per (``MPCSettings``,
``IpoptSettings``) and read the current problem from a holder, so a solve costs no construction.
By default the callbacks evaluate in float64 (``jax.enable_x64`` around the solve) so that Ipopt's
tolerances are meaningful; the problem's arrays are cast, the cost function is unchanged. The
bilinear SDF lookups make the obstacle term piecewise smooth (C0 gradient jumps at cell edges):
Ipopt copes, but may stop at ``Solved_To_Acceptable_Level`` there.

Not thread-safe: a cached solver holds the problem being solved.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxwheel.control.cost import CostSettings, CostWeights, MPCProblem, total_cost
from jaxwheel.control.mpc import MPCSettings
from jaxwheel.errors import JaxwheelError, require

try:
    import casadi
except ImportError:  # the ipopt extra: the chair PC does not need it
    raise JaxwheelError("the Ipopt cross-check needs CasADi, which is not installed: "
                        "pip install 'jaxwheel[ipopt]'") from None

HESSIANS = ("exact", "limited-memory")
BACKENDS = ("native", "callback")  # jaxwheel.control.ipopt_native | this module's callbacks
SHOOTINGS = ("single", "multiple", "stagewise")  # native NLP: controls only | states too |
# fatrop's OCP layout (states carry the previous command: ipopt_native._stagewise_symbols)
SOLVERS = ("ipopt", "fatrop")  # native NLP's solver (fatrop: the stage-wise layout only)


@dataclass(unsafe_hash=True)
class IpoptSettings:
    """Ipopt options of the cross-check (treat as immutable: instances key the solver cache)."""

    hessian: str = "exact"  # exact (jax.hessian) | limited-memory (L-BFGS from JAX gradients)
    tol: float = 1e-8  # Ipopt's tol (scaled NLP error)
    # Bilinear SDF lookups have gradient jumps at cell edges: an optimum on such a kink keeps a
    # dual infeasibility of ~1e-2 that no step reduces. Accept an iterate ("Solved To Acceptable
    # Level") once the objective has stopped changing (relative change < acceptable_obj_change_tol)
    # for acceptable_iter iterations with the overall error below acceptable_tol.
    acceptable_tol: float = 1e-1
    acceptable_obj_change_tol: float = 1e-9
    acceptable_iter: int = 5
    max_iter: int = 300
    float64: bool = True  # evaluate the JAX cost in float64 inside the callbacks
    print_level: int = 0  # Ipopt's print_level (0 = silent, 5 = per-iteration log)
    linear_solver: str = "mumps"  # the linear solver shipped with CasADi's Ipopt
    warm_mu_init: float = 1e-4  # barrier parameter at a warm start (Ipopt default 0.1 is cold)
    warm_bound_push: float = 1e-6  # warm_start_bound_push / warm_start_mult_bound_push
    backend: str = "native"  # native (CasADi expressions, ipopt_native) | callback (JAX)
    shooting: str = "multiple"  # native: multiple | single | stagewise (docs/ipopt.md)
    solver: str = "ipopt"  # native: ipopt | fatrop (shooting=stagewise)
    max_grid_cells: int = 1_000_000  # native: largest SDF grid (cells) the NLP accepts
    max_wall_time: float = 0.0  # Ipopt's max_wall_time per solve (s); 0 = no limit

    def __post_init__(self) -> None:
        require(self.hessian in HESSIANS, "hessian",
                f"must be one of {list(HESSIANS)}, got {self.hessian!r}")
        for name, allowed in (("backend", BACKENDS), ("shooting", SHOOTINGS),
                              ("solver", SOLVERS)):
            require(getattr(self, name) in allowed, name,
                    f"must be one of {list(allowed)}, got {getattr(self, name)!r}")
        require(self.solver != "fatrop" or self.shooting == "stagewise", "solver",
                "fatrop needs shooting=stagewise (its OCP stage structure)")
        require(self.max_grid_cells >= 1, "max_grid_cells",
                f"must be >= 1, got {self.max_grid_cells}")
        require(self.max_wall_time >= 0, "max_wall_time",
                f"must be >= 0 (0 = no limit), got {self.max_wall_time}")
        for name in ("tol", "acceptable_tol", "acceptable_obj_change_tol", "warm_mu_init",
                     "warm_bound_push"):
            value = getattr(self, name)
            require(isinstance(value, int | float) and math.isfinite(value) and value > 0, name,
                    f"must be > 0, got {value!r}")
        require(self.acceptable_iter >= 1, "acceptable_iter",
                f"must be >= 1, got {self.acceptable_iter}")
        require(self.max_iter >= 1, "max_iter", f"must be >= 1, got {self.max_iter}")
        require(0 <= self.print_level <= 12, "print_level",
                f"must be in [0, 12], got {self.print_level}")


class IpoptResult(NamedTuple):
    controls: np.ndarray  # (N, 2) Ipopt's solution
    cost: float  # total_cost of the solution (in the solve's precision)
    status: str  # Ipopt's return status, e.g. "Solve_Succeeded"
    iterations: int
    solve_ms: float  # wall time of the Ipopt call, callbacks included
    success: bool  # Ipopt reported success (incl. Solved_To_Acceptable_Level)
    callback_ms: float  # of solve_ms: time spent in the JAX callbacks (f, gradient, Hessian)
    lam_x: np.ndarray  # (2N,) bound multipliers (for the next warm start)
    lam_g: np.ndarray  # (2N,) or (0,) constraint multipliers


# --- the JAX side: one compiled function per shape --------------------------------------


def _flat_cost(u_flat, problem: MPCProblem, weights: CostWeights, settings: CostSettings):
    return total_cost(u_flat.reshape(-1, 2), problem, weights, settings)


_value = jax.jit(_flat_cost, static_argnums=3)
_value_and_grad = jax.jit(jax.value_and_grad(_flat_cost), static_argnums=3)
_hessian = jax.jit(jax.hessian(_flat_cost), static_argnums=3)


class _Oracle:
    """The problem being solved and its derivatives at x (memoised f + gradient, timed)."""

    def __init__(self, cost_settings: CostSettings):
        self.cost_settings = cost_settings
        self.args = None
        self.dtype = None
        self._x = None
        self._fg = None
        self.seconds = 0.0

    def set(self, problem: MPCProblem, weights: CostWeights, dtype) -> None:
        cast = lambda a: jnp.asarray(a, dtype)  # noqa: E731
        self.args = (jax.tree_util.tree_map(cast, problem), jax.tree_util.tree_map(cast, weights))
        self.dtype = dtype
        self._x, self._fg, self.seconds = None, None, 0.0

    def _value_grad(self, x: np.ndarray):
        if self._x is None or not np.array_equal(x, self._x):
            start = time.perf_counter()
            f, g = _value_and_grad(jnp.asarray(x, self.dtype), *self.args, self.cost_settings)
            self._fg = (float(f), np.asarray(g, dtype=float))
            self._x = x.copy()
            self.seconds += time.perf_counter() - start
        return self._fg

    def value(self, x):
        if self._x is not None and np.array_equal(x, self._x):
            return self._fg[0]
        # Line-search trial points need no gradient: the cheaper forward pass only.
        start = time.perf_counter()
        f = float(_value(jnp.asarray(x, self.dtype), *self.args, self.cost_settings))
        self.seconds += time.perf_counter() - start
        return f

    def gradient(self, x):
        return self._value_grad(x)[1]

    def hessian(self, x):
        start = time.perf_counter()
        h = np.asarray(_hessian(jnp.asarray(x, self.dtype), *self.args, self.cost_settings), float)
        self.seconds += time.perf_counter() - start
        return h


def _as_vector(arg) -> np.ndarray:
    return np.asarray(arg, dtype=float).reshape(-1)


class _HessianCallback(casadi.Callback):
    """Jacobian of the gradient callback: inputs (x, f, grad) -> (d grad/dx (n, n), d grad/df)."""

    def __init__(self, name, oracle: _Oracle, n: int, opts):
        casadi.Callback.__init__(self)
        self.oracle, self.n = oracle, n
        self.construct(name, opts)

    def get_n_in(self):
        return 3

    def get_n_out(self):
        return 2

    def get_sparsity_in(self, i):
        return [casadi.Sparsity.dense(self.n, 1), casadi.Sparsity.dense(1, 1),
                casadi.Sparsity.dense(1, self.n)][i]

    def get_sparsity_out(self, i):
        return casadi.Sparsity.dense(self.n, self.n) if i == 0 else casadi.Sparsity(self.n, 1)

    def eval(self, arg):
        return [casadi.DM(self.oracle.hessian(_as_vector(arg[0]))), casadi.DM(self.n, 1)]


class _GradientCallback(casadi.Callback):
    """Jacobian of the cost callback: inputs (x, f) -> (d f/dx (1, n))."""

    def __init__(self, name, oracle: _Oracle, n: int, exact_hessian: bool, opts):
        casadi.Callback.__init__(self)
        self.oracle, self.n, self.exact_hessian = oracle, n, exact_hessian
        self._children = []  # keep derived callbacks alive
        self.construct(name, opts)

    def get_n_in(self):
        return 2

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return casadi.Sparsity.dense(self.n, 1) if i == 0 else casadi.Sparsity.dense(1, 1)

    def get_sparsity_out(self, i):
        return casadi.Sparsity.dense(1, self.n)

    def eval(self, arg):
        return [casadi.DM(self.oracle.gradient(_as_vector(arg[0]))).T]

    def has_jacobian(self):
        return self.exact_hessian

    def get_jacobian(self, name, inames, onames, opts):
        child = _HessianCallback(name, self.oracle, self.n, opts)
        self._children.append(child)
        return child


class _CostCallback(casadi.Callback):
    """The JAX cost as a CasADi function of the flattened controls: x (n, 1) -> f (1, 1)."""

    def __init__(self, name, oracle: _Oracle, n: int, exact_hessian: bool):
        casadi.Callback.__init__(self)
        self.oracle, self.n, self.exact_hessian = oracle, n, exact_hessian
        self._children = []
        self.construct(name, {"enable_fd": False})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return casadi.Sparsity.dense(self.n, 1)

    def get_sparsity_out(self, i):
        return casadi.Sparsity.dense(1, 1)

    def eval(self, arg):
        return [casadi.DM(self.oracle.value(_as_vector(arg[0])))]

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        child = _GradientCallback(name, self.oracle, self.n, self.exact_hessian, opts)
        self._children.append(child)
        return child


# --- the CasADi side: one solver per (settings, options, warm) ----------------------------


def ipopt_options(options: IpoptSettings) -> dict:
    """Ipopt's own options of ``options`` (the callback and the native NLP alike)."""
    return {
        "tol": options.tol,
        "acceptable_tol": options.acceptable_tol,
        "acceptable_obj_change_tol": options.acceptable_obj_change_tol,
        "acceptable_iter": options.acceptable_iter,
        "max_iter": options.max_iter,
        "print_level": options.print_level,
        "linear_solver": options.linear_solver,
        "hessian_approximation": options.hessian,
        "sb": "yes",
    }


def warm_start_options(options: IpoptSettings) -> dict:
    """The Ipopt options added for a warm-started solve."""
    return {"warm_start_init_point": "yes", "mu_init": options.warm_mu_init,
            "warm_start_bound_push": options.warm_bound_push,
            "warm_start_mult_bound_push": options.warm_bound_push}


class _Solver:
    def __init__(self, settings: MPCSettings, options: IpoptSettings, warm: bool):
        n = 2 * settings.horizon
        self.n = n
        self.oracle = _Oracle(settings.cost)
        exact = options.hessian == "exact"
        self.callback = _CostCallback("jax_mpc_cost", self.oracle, n, exact)
        x = casadi.MX.sym("u", n)
        nlp = {"x": x, "f": self.callback(x)}
        self.accel = settings.accel_limited
        if self.accel:
            # g = D x, D the first difference over time per input; g_0 = u_0 (u_prev in bounds).
            diff = np.eye(n) - np.eye(n, k=-2)
            nlp["g"] = casadi.mtimes(casadi.DM(diff), x)
        ipopt_opts = ipopt_options(options)
        if warm:
            ipopt_opts.update(warm_start_options(options))
        opts = {"ipopt": ipopt_opts, "print_time": False, "verbose": False}
        self.solver = casadi.nlpsol("mpc_ipopt", "ipopt", nlp, opts)
        horizon = settings.horizon
        self.lbx = np.tile([settings.v_min, settings.w_min], horizon)
        self.ubx = np.tile([settings.v_max, settings.w_max], horizon)
        if self.accel:
            self.step = np.tile([settings.dv_max, settings.dw_max], horizon)


_SOLVERS: dict = {}


def _get_solver(settings: MPCSettings, options: IpoptSettings, warm: bool) -> _Solver:
    key = (settings, options, warm)
    if key not in _SOLVERS:
        _SOLVERS[key] = _Solver(settings, options, warm)
    return _SOLVERS[key]


def shift(sequence: np.ndarray) -> np.ndarray:
    """A per-step sequence (N, ...) shifted one step (last element repeated): the warm start."""
    sequence = np.asarray(sequence)
    return np.concatenate([sequence[1:], sequence[-1:]], axis=0)


def solve_ipopt(
    problem: MPCProblem,
    weights: CostWeights | None,
    settings: MPCSettings,
    u0=None,
    warm: IpoptResult | None = None,
    options: IpoptSettings | None = None,
) -> IpoptResult:
    """Solve the MPC's NLP (see the module docstring) with Ipopt.

    ``weights``: the cost weights (``None`` = ``problem.weights``). Initial guess: ``u0`` (N, 2)
    if given, else the previous cycle's solution ``warm`` shifted one step, else zeros (a cold
    start). With ``warm`` Ipopt also starts from its shifted multipliers
    (``warm_start_init_point``), as a receding-horizon controller would.
    """
    options = IpoptSettings() if options is None else options
    weights = problem.weights if weights is None else weights
    solver = _get_solver(settings, options, warm is not None)
    horizon = settings.horizon
    if u0 is not None:
        x0 = np.asarray(u0, dtype=float).reshape(horizon, 2)
    elif warm is not None:
        x0 = shift(warm.controls)
    else:
        x0 = np.zeros((horizon, 2))
    args = {"x0": x0.reshape(-1), "lbx": solver.lbx, "ubx": solver.ubx}
    if solver.accel:
        u_prev = np.asarray(problem.u_prev, dtype=float).reshape(2)
        offset = np.zeros(solver.n)
        offset[:2] = u_prev
        args["lbg"] = offset - solver.step
        args["ubg"] = offset + solver.step
    if warm is not None:
        args["lam_x0"] = shift(np.reshape(warm.lam_x, (horizon, 2))).reshape(-1)
        if solver.accel and np.size(warm.lam_g) == solver.n:
            args["lam_g0"] = shift(np.reshape(warm.lam_g, (horizon, 2))).reshape(-1)
    dtype = jnp.float64 if options.float64 else jnp.float32
    with jax.enable_x64(options.float64):
        solver.oracle.set(problem, weights, dtype)
        start = time.perf_counter()
        sol = solver.solver(**args)
        elapsed = time.perf_counter() - start
        stats = solver.solver.stats()
        controls = np.asarray(sol["x"], dtype=float).reshape(horizon, 2)
        cost = solver.oracle.value(controls.reshape(-1))
    return IpoptResult(
        controls=controls,
        cost=float(cost),
        status=str(stats.get("return_status", "unknown")),
        iterations=int(stats.get("iter_count", -1)),
        solve_ms=1e3 * elapsed,
        success=bool(stats.get("success", False)),
        callback_ms=1e3 * solver.oracle.seconds,
        lam_x=np.asarray(sol["lam_x"], dtype=float).reshape(-1),
        lam_g=np.asarray(sol["lam_g"], dtype=float).reshape(-1),
    )


def evaluate_cost(controls, problem: MPCProblem, weights: CostWeights | None,
                  settings: MPCSettings, float64: bool = True) -> float:
    """``total_cost`` of controls (N, 2), in float64 by default (to compare solvers' optima)."""
    weights = problem.weights if weights is None else weights
    dtype = jnp.float64 if float64 else jnp.float32
    with jax.enable_x64(float64):
        cast = lambda a: jnp.asarray(a, dtype)  # noqa: E731
        value, _ = _value_and_grad(
            jnp.asarray(np.asarray(controls, dtype=float).reshape(-1), dtype),
            jax.tree_util.tree_map(cast, problem), jax.tree_util.tree_map(cast, weights),
            settings.cost,
        )
        return float(value)


def max_violation(controls, u_prev, settings: MPCSettings) -> float:
    """Largest violation (>= 0) of the input bounds and (if enforced) acceleration limits."""
    u = np.asarray(controls, dtype=float).reshape(-1, 2)
    lo = np.array([settings.v_min, settings.w_min])
    hi = np.array([settings.v_max, settings.w_max])
    worst = max(0.0, float(np.max(lo - u)), float(np.max(u - hi)))
    if settings.accel_limited:
        prev = np.asarray(u_prev, dtype=float).reshape(1, 2)
        du = np.abs(np.diff(np.concatenate([prev, u]), axis=0))
        worst = max(worst, float(np.max(du - np.array([settings.dv_max, settings.dw_max]))))
    return worst
