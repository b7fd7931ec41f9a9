"""Config schema of the ``controller`` group: the SLERP-MPC local controller.

YAML files live in ``configs/controller/`` (``slerp_mpc.yaml`` is the default). The cost weights
keep the paper's names (eq. 4): ``lambda_`` (tracking, J1 + J2; ``lambda`` is a Python keyword,
so the field carries a trailing underscore: ``controller.weights.lambda_=2``), ``beta`` (effort
v^2, J3) and ``gamma`` (via points, J4 + J5). Every other term a real chair needs has its own
weight; ``weights.<term> = 0`` switches a term off.

Sections (each a dataclass with its own checks): ``reference`` (the horizon reference),
``via`` (via points), ``weights``, ``cost`` (margins and sizes of the cost), ``solver``,
``safety``, ``recovery`` and ``goal`` (arrival); the top level keeps ``name``, ``horizon``,
``dt`` and ``use_accel_limits``. So ``controller.solver.n_iters=10``,
``controller.via.method=decoupled``. The baselines' schemas reuse :class:`GoalConfig` and
:class:`RecoveryConfig` (the Supervisor's sections). A key of the flat schema before the
sections (``controller.n_iters``) is a ConfigError naming its new key (:data:`OLD_KEYS`).

Discretisation: the MPC predicts ``horizon`` steps of ``dt`` seconds (default 30 x 0.1 s = 3 s).
``dt`` is the model's step, independent of how often the controller is called (10 Hz in the
simulator, 20 Hz on the bridge); the control period only enters the braking law of the safety
layer (``make_controller(cfg, robot, dt=control_period)``).
"""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass, field, fields
from typing import ClassVar

from jaxwheel.errors import require

VIA_METHODS = ("sclerp", "decoupled", "paper_appendix", "none")
OPTIMIZERS = ("lbfgs", "adam")  # refinement of the best candidates (jaxwheel.control.mpc)
LBFGS_FORMS = ("compact", "two_loop")  # how the L-BFGS direction is computed (same result)
FOOTPRINT_MODELS = ("rectangle", "circles")  # the footprint the clearance is measured on


@dataclass
class CostWeightsConfig:
    """Weights of the MPC cost terms (each term is a sum over the horizon's steps k = 1..N).

    Units: positions in metres, headings enter as 2 (1 - cos(error)) ~ error^2 (rad^2), inputs in
    m/s and rad/s. The defaults were chosen so that tracking dominates effort (the steady lag
    behind a reference moving at 0.3 m/s is ~1 cm) and a 5 cm intrusion into the obstacle margin
    costs as much as ~0.25 m of tracking error over the whole horizon.
    """

    lambda_: float = 1.0  # paper's lambda: squared x/y error to the reference (J1 + J2)
    beta: float = 0.1  # paper's beta: v^2 effort (J3)
    gamma: float = 0.5  # paper's gamma: squared x/y error to the via points (J4 + J5)
    via_heading: float = 0.1  # heading error at the via points (not in the paper)
    heading: float = 0.2  # heading error to the reference at every step (directional movement)
    omega: float = 0.1  # w^2 effort
    rate_v: float = 20.0  # (v_k - v_{k-1})^2 incl. the previous command: rider comfort
    rate_w: float = 5.0  # (w_k - w_{k-1})^2
    terminal: float = 5.0  # squared x/y error of the last predicted pose to the last reference
    terminal_heading: float = 2.0  # heading error of the last predicted pose (turn to goal heading)
    obstacle: float = 200.0  # squared hinge of (obstacle_margin - clearance) at footprint circles
    state_bounds: float = 100.0  # squared violation of the local-map window (eq. 5) as a penalty
    moving_obstacle: float = 200.0  # squared hinge of the clearance to predicted moving discs

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            require(
                isinstance(value, int | float) and not isinstance(value, bool),
                f"weights.{f.name}",
                f"must be a number, got {value!r}",
            )
            require(
                math.isfinite(value) and value >= 0,
                f"weights.{f.name}",
                f"must be finite and >= 0, got {value}",
            )


def _at_least(section, minimum, *names: str) -> None:
    """ConfigError naming ``<section>.<name>`` unless each field is a finite number >= minimum."""
    for name in names:
        value = getattr(section, name)
        require(math.isfinite(value) and value >= minimum, f"{section.SECTION}.{name}",
                f"must be >= {minimum:g}, got {value}")


def _above(section, bound, *names: str) -> None:
    """ConfigError naming ``<section>.<name>`` unless each field is a finite number > bound."""
    for name in names:
        value = getattr(section, name)
        require(math.isfinite(value) and value > bound, f"{section.SECTION}.{name}",
                f"must be > {bound:g}, got {value}")


@dataclass
class ReferenceConfig:
    """The horizon reference along the path (jaxwheel.control.reference)."""

    SECTION: ClassVar[str] = "reference"

    nominal_speed: float = 0.3  # m/s along the path (v_max 0.4 leaves room to catch up)
    goal_decel: float = 0.15  # m/s^2: reference speed sqrt(2 a d) near the goal (gentle stop)
    heading_blend_distance: float = 1.0  # m before the goal where headings blend to the goal's
    # true: drive along the path's own heading and turn to the goal heading in place once within
    # goal.tolerance_xy (a unicycle cannot remove the sideways offset that turning on the way
    # leaves); false: blend the reference headings over heading_blend_distance (paper style).
    turn_at_goal: bool = True
    turn_release_distance: float = 0.3  # m: the final turn ends only this far from the goal
    # Gaussian smoothing (std, m of arclength) of a forward path's positions before the
    # reference follows it, headings from the smoothed tangents (jaxwheel.control.reference.
    # smooth_path); 0: the path as planned. Manoeuvres (reverse, in-place turns) never.
    path_smoothing_m: float = 0.0
    # rad/s: on a forward path the reference slows where the path curves so that it turns at
    # most this fast (speed <= curve_turn_rate / curvature, braked at goal_decel;
    # jaxwheel.control.curve_speed); 0: nominal_speed everywhere. Curvature: the heading
    # change over a centred curve_window_m of arclength.
    curve_turn_rate: float = 0.0
    curve_window_m: float = 0.4
    # With path_smoothing_m > 0: a path that is a manoeuvre only by reverse steps / in-place
    # turns within start_wiggle_m (and start_wiggle_rad of turning) of the chair is smoothed
    # and followed forward from after them (replans start with such few-cm back-and-forths;
    # jaxwheel.control.reference.drop_start_wiggle); 0: never.
    start_wiggle_m: float = 0.0
    start_wiggle_rad: float = 0.3

    def __post_init__(self) -> None:
        _above(self, 0, "nominal_speed", "goal_decel", "curve_window_m")
        _at_least(self, 0, "heading_blend_distance", "turn_release_distance", "path_smoothing_m",
                  "curve_turn_rate", "start_wiggle_m", "start_wiggle_rad")


@dataclass
class ViaConfig:
    """The via points (jaxwheel.control.via_points)."""

    SECTION: ClassVar[str] = "via"

    method: str = "sclerp"  # sclerp | decoupled | paper_appendix | none
    taus: list[float] = field(default_factory=lambda: [0.25, 0.5, 0.75])  # step round(tau N)

    def __post_init__(self) -> None:
        require(self.method in VIA_METHODS, "via.method",
                f"must be one of {list(VIA_METHODS)}, got {self.method!r}")
        taus = list(self.taus)
        require(len(taus) >= 1, "via.taus", "must hold at least one value")
        require(all(0.0 < t <= 1.0 for t in taus), "via.taus",
                f"each tau must be in (0, 1], got {taus}")


@dataclass
class CostTermsConfig:
    """Our cost terms beyond the paper's eq. (4)-(5), each switchable (``controller.cost.terms.
    <term>=false`` zeroes its weight; jaxwheel.control.cost.EXTRA_TERMS). The paper's own terms
    (tracking J1 + J2, effort_v J3, via J4 + J5, the eq. 5 window state_bounds) are always on.
    ``controller/cost=paper`` switches every one off (and the acceleration limits,
    ``use_accel_limits``: eq. 5 bounds the inputs only); ``controller/cost=ours`` (the
    default) keeps them all."""

    SECTION: ClassVar[str] = "cost.terms"

    via_heading: bool = True
    heading: bool = True
    effort_w: bool = True  # weight omega
    rate_v: bool = True
    rate_w: bool = True
    terminal: bool = True
    terminal_heading: bool = True
    obstacle: bool = True
    moving_obstacle: bool = True

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            require(isinstance(value, bool), f"cost.terms.{f.name}",
                    f"must be true or false, got {value!r}")


@dataclass
class CostConfig:
    """Margins and sizes of the cost's obstacle and window terms (jaxwheel.control.cost), and
    which of our terms beyond the paper's are on (``terms``)."""

    SECTION: ClassVar[str] = "cost"

    # The footprint the obstacle term reads the SDF on. circles: the robot's covering circles
    # (they reach 2.6 cm beyond the WHILL's sides: in a 0.80 m door they see 0.097 m of its
    # 0.123 m a side). rectangle: footprint_points on the rectangle's boundary, 2.6 cm closer to
    # the truth along the sides but one SDF lookup per point per step; measured (in-process,
    # same host, same problem): the MPC step 2.3x the circles' at 16 points, 3.0x at 24, 4.9x
    # at 40, so it is not the default (bench.py's +25 % budget). The safety check measures the
    # exact rectangle in either case (safety.footprint_model).
    footprint_model: str = "circles"
    # rectangle only: points on the rectangle's boundary (corners included, the rest spread by
    # edge length): 40 on the WHILL = 7.9 cm apart, which sees a point obstacle (a door jamb's
    # corner) at 0.12 m at most 0.6 cm too far; the SDF's own error near a cell's corner is
    # larger (up to ~2 cm at 5 cm cells, see cost.footprint_clearance)
    footprint_points: int = 40
    # m: clearance below which the obstacle cost starts at full speed (safety.full_speed); it
    # shrinks with the predicted speed to min_obstacle_margin at safety.creep_speed (the curve
    # of jaxwheel.control.clearance). At full speed it stays 3 cm above the safety margin, a
    # cushion for the SDF's error near corners. At creep speed it equals safety.min_margin: the
    # covering circles already reach 2.6 cm past the chair's sides, which is the cushion there
    # (narrow48, 40 feasible doors and gaps: 35 reached with 0.06, 39 with 0.03; public 17/17,
    # paper_corridor 8/8 with 0.03).
    obstacle_margin: float = 0.08
    min_obstacle_margin: float = 0.03
    moving_obstacle_margin: float = 0.3  # m: same for predicted moving discs (people)
    max_moving_obstacles: int = 8  # static K of the moving-obstacle hook (nearest kept)
    local_window_half_size: float = 3.0  # m: eq. 5 state bounds = pose +- this, within the map
    state_bounds_margin: float = 0.3  # m kept inside the window before the penalty starts
    terms: CostTermsConfig = field(default_factory=CostTermsConfig)

    def __post_init__(self) -> None:
        sections_from_dicts(self)
        require(self.footprint_model in FOOTPRINT_MODELS, "cost.footprint_model",
                f"must be one of {list(FOOTPRINT_MODELS)}, got {self.footprint_model!r}")
        _at_least(self, 0, "obstacle_margin", "min_obstacle_margin", "moving_obstacle_margin",
                  "state_bounds_margin")
        require(self.min_obstacle_margin <= self.obstacle_margin, "cost.min_obstacle_margin",
                f"must be <= cost.obstacle_margin ({self.obstacle_margin}), the margin at full "
                f"speed, got {self.min_obstacle_margin}")
        _at_least(self, 1, "max_moving_obstacles")
        _at_least(self, 4, "footprint_points")
        require(self.local_window_half_size > self.state_bounds_margin,
                "cost.local_window_half_size",
                f"must be > state_bounds_margin, got {self.local_window_half_size}")


@dataclass
class SolverConfig:
    """The sampling + refinement solver (jaxwheel.control.mpc, MPCSettings.from_config)."""

    SECTION: ClassVar[str] = "solver"

    n_samples: int = 256  # sampled control sequences besides the fixed candidates (0..thousands)
    n_refine: int = 4  # best candidates refined by gradient iterations
    # (n_refine 1 with n_samples 0, controller=slerp_mpc_fast: the controller step 2.7x cheaper, the
    # closed loop 21x instead of 15x real time on paper_corridor with the planar scan and the
    # true pose, 8/8, but more stalls and 78 % instead of 100 % within 1 % of Ipopt; measured
    # 2026-12-20, see configs/controller/slerp_mpc_fast.yaml)
    # lbfgs: optax.scale_by_lbfgs + a parallel line search (measured on 50 cross-check problems:
    # 94 % within 1 % of Ipopt at ~2x the step time of adam x 25, which reached 5 %).
    optimizer: str = "lbfgs"
    n_iters: int = 40  # iterations per refined candidate (unrolled, differentiable)
    # lbfgs only: at most this many iterations when the solve is warm-started (the previous
    # cycle's solution is valid; 0: n_iters, the default). A speed knob, off by default because
    # it costs optimality (measured, see docs/experiments.md): with 8 the closed-loop bench's
    # solve fell from 3.2 to 2.35 ms (median) with every cost within 0.6 % of the full run and
    # paper_corridor still 8/8, but on bench.py's warm-started Ipopt problems 85 % instead of
    # 95 % came within 1 % of Ipopt. Cold solves (first cycle, after a stop, the Ipopt
    # cross-check) always keep n_iters.
    n_iters_warm: int = 0
    # lbfgs only: a candidate has stalled when an iteration lowers its cost by less than this
    # (relative); once every refined candidate stalled twice in a row the remaining iterations
    # are skipped at run time (0: only when no trial step lowers the cost at all)
    refine_tol: float = 1e-4
    # lbfgs only: a candidate whose cost is this much (relative) above the best one's no longer
    # holds the early stop back (inf: off). Measured in closed loop: 1.0 cuts the median
    # iterations from 24 to 18 (costs within 0.12 % of the full run), the cross-checks unchanged;
    # 0.3 (17 iterations) lost one of the 20 problems of bench.py's Ipopt section.
    refine_prune: float = 1.0
    # lbfgs only, warm-started solves only: after refine_keep_after iterations only the
    # refine_keep cheapest candidates hold the early stop back (refine_keep 0: off). In closed
    # loop the cold candidates (samples, braking, turning) converge slowly and rarely win.
    # Measured (2026-12-17): 2 after 5 cut the closed-loop bench's median iterations from 20 to
    # 8 and its solve from 5.96 to 4.03 ms, every cost within 0.52 % of the full run; bench.py's
    # warm-started Ipopt problems 92 % within 1 % of Ipopt, as without it (40 problems); 1
    # after 5 (3.13 ms) fell to 85 %. Cold solves (first cycle, the Ipopt cross-check) unchanged.
    refine_keep: int = 2
    refine_keep_after: int = 5
    learning_rate: float = 0.15  # adam only: step in the bounded parametrisation (atanh units)
    lbfgs_memory: int = 10  # lbfgs only: curvature pairs kept
    # lbfgs only: how the direction is computed, the same direction either way (tested):
    # compact (jaxwheel.control.lbfgs, a few small matrix products) or two_loop
    # (optax.scale_by_lbfgs's recursion, two loops of lbfgs_memory steps; on XLA:CPU every loop
    # step has a fixed cost: 2.81 vs 2.86 ms per closed-loop bench solve, measured)
    lbfgs_form: str = "compact"
    # lbfgs only: trial step sizes of the line search, all evaluated at once (the best is taken)
    lbfgs_step_sizes: list[float] = field(default_factory=lambda: [1.0, 0.5, 0.25, 0.1, 0.03])
    # |tanh z| of the refinement's starting points is clipped to this: candidates on the rate
    # limits would start in tanh saturation, where the gradient vanishes (0.999: ~no clip)
    refine_tanh_max: float = 0.6
    # Std of the smooth sampling noise (measured on 100 cross-check problems, seeds 0-1: 0.2
    # reaches 95 % within 1 % of Ipopt, 0.12 reaches 92 %)
    sample_std_v: float = 0.2  # m/s, on v
    sample_std_w: float = 0.2  # rad/s, on w
    sample_knots: int = 4  # knots of the piecewise-linear sampling noise over the horizon
    seed: int = 0  # PRNG seed of the sampled candidates

    def __post_init__(self) -> None:
        _at_least(self, 0, "n_samples", "n_iters", "sample_std_v", "sample_std_w")
        _at_least(self, 1, "n_refine", "lbfgs_memory")
        _at_least(self, 2, "sample_knots")
        _above(self, 0, "learning_rate")
        require(self.optimizer in OPTIMIZERS, "solver.optimizer",
                f"must be one of {list(OPTIMIZERS)}, got {self.optimizer!r}")
        require(0 <= self.refine_tol < 1, "solver.refine_tol",
                f"must be in [0, 1), got {self.refine_tol}")
        require(self.n_iters_warm >= 0, "solver.n_iters_warm",
                f"must be >= 0 (0: n_iters), got {self.n_iters_warm}")
        require(self.refine_prune >= 0, "solver.refine_prune",
                f"must be >= 0 (inf: off), got {self.refine_prune}")
        require(self.refine_keep >= 0, "solver.refine_keep",
                f"must be >= 0 (0: off), got {self.refine_keep}")
        _at_least(self, 0, "refine_keep_after")
        require(self.lbfgs_form in LBFGS_FORMS, "solver.lbfgs_form",
                f"must be one of {', '.join(LBFGS_FORMS)}, got {self.lbfgs_form!r}")
        steps = list(self.lbfgs_step_sizes)
        require(len(steps) >= 1 and all(math.isfinite(a) and a > 0 for a in steps),
                "solver.lbfgs_step_sizes",
                f"must be a non-empty list of finite values > 0, got {steps}")
        require(0 < self.refine_tanh_max < 1, "solver.refine_tanh_max",
                f"must be in (0, 1), got {self.refine_tanh_max}")


@dataclass
class SafetyConfig:
    """The safety layer's check of each used prediction (jaxwheel.control.safety)."""

    SECTION: ClassVar[str] = "safety"

    # m: required footprint clearance of a used prediction at full speed (full_speed); it
    # shrinks with the predicted speed to min_margin at creep_speed, linear between, as a
    # careful driver closes in on a door frame only slowly (jaxwheel.control.clearance.
    # speed_margin; the cost's margins follow the same curve). The footprint never may touch.
    margin: float = 0.05
    min_margin: float = 0.03  # m at |v| + R |w| <= creep_speed (R: circumscribed radius)
    creep_speed: float = 0.1  # m/s
    full_speed: float = 0.3  # m/s (the nominal speed)
    # rectangle: the exact distance from the footprint rectangle to the obstacle cells
    # (jaxwheel.control.exact_clearance; ~10 % of a step, measured); circles: the cost's
    # covering circles on the SDF (the check before the rectangle)
    footprint_model: str = "rectangle"
    # cells: half-size of the window around the footprint searched for occupied cells by the
    # exact clearance; it reaches (14 - 0.5) 0.05 - 0.565 = 0.11 m beyond the
    # WHILL at 5 cm cells, beyond that the SDF-sampled clearance is used
    exact_window_cells: int = 14
    horizon_s: float = 1.5  # s of the prediction that must keep that clearance
    escape_slack: float = 0.01  # m: when already closer than the margin, do not get closer
    # Within goal_margin_radius of the goal, cost.obstacle_margin and safety.margin are capped at
    # the goal pose's own footprint clearance minus goal_margin_slack (never below 0): a goal in
    # a tight spot (or beside walls the mapper drew a cell thick) stays reachable. 0 disables.
    goal_margin_radius: float = 1.0  # m
    goal_margin_slack: float = 0.01  # m

    def __post_init__(self) -> None:
        _at_least(self, 0, "margin", "min_margin", "creep_speed", "escape_slack",
                  "goal_margin_radius", "goal_margin_slack")
        _at_least(self, 1, "exact_window_cells")
        require(self.footprint_model in FOOTPRINT_MODELS, "safety.footprint_model",
                f"must be one of {list(FOOTPRINT_MODELS)}, got {self.footprint_model!r}")
        require(self.min_margin <= self.margin, "safety.min_margin",
                f"must be <= safety.margin ({self.margin}), the margin at full speed, "
                f"got {self.min_margin}")
        require(math.isfinite(self.full_speed) and self.full_speed > self.creep_speed,
                "safety.full_speed",
                f"must be > safety.creep_speed ({self.creep_speed}), got {self.full_speed}")
        _above(self, 0, "horizon_s")


@dataclass
class RecoveryConfig:
    """What a controller does after failed cycles (shared with the baselines' Supervisor)."""

    SECTION: ClassVar[str] = "recovery"

    gamma_scale: float = 0.1  # via weight multiplier while recovering
    hold_cycles: int = 10  # successful cycles kept in recovery mode after a failure
    max_cycles: int = 30  # failed cycles (infeasible or stuck) before a safe stop
    stuck_time_s: float = 8.0  # s without progress that count as blocked (.inf: no check)
    stuck_progress_m: float = 0.05  # m (remaining path + 0.5 m/rad heading error) per window

    def __post_init__(self) -> None:
        require(0 <= self.gamma_scale <= 1, "recovery.gamma_scale",
                f"must be in [0, 1], got {self.gamma_scale}")
        _at_least(self, 1, "hold_cycles", "max_cycles")
        _above(self, 0, "stuck_progress_m")
        # (.inf turns the progress check off: the baselines' default)
        require(self.stuck_time_s > 0, "recovery.stuck_time_s",
                f"must be > 0 s (.inf: no progress check), got {self.stuck_time_s}")


@dataclass
class GoalConfig:
    """Arrival (shared with the baselines' Supervisor). Tighter than the judge's 0.10 m /
    0.10 rad: the controller acts on the noisy pose estimate and the chair coasts a little after
    the zero command (actuator lag)."""

    SECTION: ClassVar[str] = "goal"

    tolerance_xy: float = 0.05  # m
    tolerance_theta: float = 0.05  # rad

    def __post_init__(self) -> None:
        _above(self, 0, "tolerance_xy", "tolerance_theta")


# The flat keys of ControllerConfig before it had sections -> their dotted keys now: a user's
# file or command line with an old key gets "controller.n_iters: moved to
# controller.solver.n_iters" (jaxwheel.config.check_known_keys).
OLD_KEYS = {
    **{k: f"reference.{k}" for k in ("nominal_speed", "goal_decel", "heading_blend_distance",
                                     "turn_at_goal", "turn_release_distance")},
    "via_method": "via.method", "via_taus": "via.taus",
    **{k: f"cost.{k}" for k in ("obstacle_margin", "moving_obstacle_margin",
                                "max_moving_obstacles", "local_window_half_size",
                                "state_bounds_margin")},
    **{k: f"solver.{k}" for k in (
        "n_samples", "n_refine", "optimizer", "n_iters", "n_iters_warm", "refine_tol",
        "refine_prune", "refine_keep", "refine_keep_after", "learning_rate", "lbfgs_memory",
        "lbfgs_form", "lbfgs_step_sizes", "refine_tanh_max", "sample_std_v", "sample_std_w",
        "sample_knots", "seed")},
    **{f"safety_{k}": f"safety.{k}" for k in ("margin", "horizon_s", "escape_slack")},
    "goal_margin_radius": "safety.goal_margin_radius",
    "goal_margin_slack": "safety.goal_margin_slack",
    "recovery_gamma_scale": "recovery.gamma_scale",
    "recovery_hold_cycles": "recovery.hold_cycles",
    "max_recovery_cycles": "recovery.max_cycles",
    "stuck_time_s": "recovery.stuck_time_s",
    "stuck_progress_m": "recovery.stuck_progress_m",
    "goal_tolerance_xy": "goal.tolerance_xy",
    "goal_tolerance_theta": "goal.tolerance_theta",
}


@dataclass
class ControllerConfig:
    """The SLERP-MPC local controller (and the registry key of the baselines: ``name``)."""

    MOVED_KEYS: ClassVar[dict[str, str]] = OLD_KEYS

    name: str = "slerp_mpc"
    # --- prediction model -------------------------------------------------------------------
    horizon: int = 30  # N steps
    dt: float = 0.1  # s per MPC step (model discretisation, not the control period)
    use_accel_limits: bool = True  # rate bounds |u_k - u_{k-1}| <= (a_max, alpha_max) * dt
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    via: ViaConfig = field(default_factory=ViaConfig)
    weights: CostWeightsConfig = field(default_factory=CostWeightsConfig)
    cost: CostConfig = field(default_factory=CostConfig)
    solver: SolverConfig = field(default_factory=SolverConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    recovery: RecoveryConfig = field(default_factory=RecoveryConfig)
    goal: GoalConfig = field(default_factory=GoalConfig)

    def __post_init__(self) -> None:
        sections_from_dicts(self)
        require(isinstance(self.name, str) and self.name != "", "name", "must be non-empty")
        require(self.horizon >= 2, "horizon", f"must be >= 2, got {self.horizon}")
        require(math.isfinite(self.dt) and self.dt > 0, "dt", f"must be > 0, got {self.dt}")
        require(
            self.safety.horizon_s <= self.horizon * self.dt + 1e-9,
            "safety.horizon_s",
            f"must be in (0, horizon * dt = {self.horizon * self.dt:g}], "
            f"got {self.safety.horizon_s}",
        )

    @property
    def safety_steps(self) -> int:
        """Prediction steps checked by the safety layer: ceil(safety.horizon_s / dt)."""
        return min(self.horizon, max(1, math.ceil(self.safety.horizon_s / self.dt - 1e-9)))


def sections_from_dicts(config) -> None:
    """Turn the dict-valued sections of a dataclass built from Python
    (``ControllerConfig(solver={"n_iters": 10})``) into their dataclasses, unknown keys named."""
    from jaxwheel.config import check_known_keys

    hints = typing.get_type_hints(type(config))
    for f in fields(config):
        value, schema = getattr(config, f.name), hints[f.name]
        if isinstance(value, dict) and dataclasses.is_dataclass(schema):
            check_known_keys(value, schema, f.name)
            setattr(config, f.name, schema(**value))


CONFIG_SCHEMAS = {"controller": ControllerConfig}
