"""The SLERP-MPC local controller (``LocalController``) and the controller registry.

``make_controller(cfg, robot, dt)`` builds the controller registered under ``cfg.name``
(baselines register theirs with :func:`register_controller`). ``dt`` is the control period (s)
at which ``compute`` is called; it sets the braking law and the clock of the stuck detector.

One cycle of :class:`SlerpMPCController`:

1. Non-finite numbers anywhere in the input -> zero command, status ``nan`` (never raises).
2. After a safe stop the command stays zero until ``reset()`` (a new goal).
3. Within the goal tolerances -> zero command, status ``arrived``.
4. Reference (:mod:`reference`), via points (:mod:`via_points`), one ``solve_mpc``. With
   ``reference.turn_at_goal`` the reference follows the path's own heading up to the goal; once within
   ``goal.tolerance_xy`` the reference is the goal pose (turn in place to the goal heading) until
   the chair is ``reference.turn_release_distance`` away again (hysteresis against pose noise).
5. Safety layer: a solution is used only if its prediction keeps the footprint clear by
   ``safety.margin`` over ``safety.horizon_s`` (:mod:`safety`). Otherwise the cycle *fails*: the
   command brakes within the acceleration limits (status ``infeasible``) and the next cycles
   recover: the via weights are relaxed (x ``recovery.gamma_scale``), the planner is asked to
   replan (``request_replan``), and once the chair has (nearly) stopped it rotates in place towards
   the reference if that rotation is collision-free (status ``recovering``). A chair that makes no
   progress for ``recovery.stuck_time_s`` (blocked, walled off) also counts as failing. After
   ``recovery.max_cycles`` failed cycles without ``recovery.hold_cycles`` good cycles in between,
   the controller reports ``safe_stop``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxwheel.control.config import ControllerConfig
from jaxwheel.control.cost import (
    TERM_NAMES,
    CostWeights,
    MovingObstacles,
    MPCProblem,
    ObstacleField,
    pack_sdf,
    switched_weights,
)
from jaxwheel.control.interface import (
    STATUS_OK,
    STATUS_RECOVERING,
    ControlInput,
    LocalController,
    to_host,
)
from jaxwheel.control.mpc import (
    STATUS_CODES,
    MPCSettings,
    _solve,
    init_state,
)
from jaxwheel.control.problem import build_problem, cycle_reference, final_turn
from jaxwheel.control.reference import PreparedPath, prepare_path, wrap
from jaxwheel.control.supervisor import StepOutcome, Supervisor, progress_measure
from jaxwheel.errors import ConfigError
from jaxwheel.maps.sdf import SignedDistanceField, to_device
from jaxwheel.robot import WheelchairParams

ControllerFactory = Callable[[ControllerConfig, WheelchairParams, float], LocalController]
_REGISTRY: dict[str, ControllerFactory] = {}

# Rotation-in-place recovery starts once the chair is this slow (m/s).
_STOPPED_SPEED = 0.02


def register_controller(name: str) -> Callable[[ControllerFactory], ControllerFactory]:
    """Decorator: make ``make_controller`` build ``factory(cfg, robot, dt)`` for ``cfg.name``."""

    def deco(factory: ControllerFactory) -> ControllerFactory:
        _REGISTRY[name] = factory
        return factory

    return deco


def available_controllers() -> list[str]:
    return sorted(_REGISTRY)


def make_controller(
    cfg: ControllerConfig, robot: WheelchairParams, dt: float | None = None
) -> LocalController:
    """The local controller named ``cfg.name``; ``dt`` = control period (default ``cfg.dt``)."""
    if not isinstance(cfg, ControllerConfig):
        from jaxwheel.config import schemas, to_object

        # Baselines have their own schemas, registered as "controller/<name>".
        name = cfg.get("name") if hasattr(cfg, "get") else getattr(cfg, "name", None)
        group = f"controller/{name}"
        cfg = to_object(cfg, group if group in schemas() else "controller")
    if cfg.name not in _REGISTRY:
        raise ConfigError(
            f"controller.name: unknown controller {cfg.name!r}, expected one of "
            f"{available_controllers()}"
        )
    period = cfg.dt if dt is None else float(dt)
    if not (np.isfinite(period) and period > 0):
        raise ConfigError(f"dt: control period must be > 0 s, got {dt}")
    return _REGISTRY[cfg.name](cfg, robot, period)


def sdf_extent(sdf: SignedDistanceField) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned world bounds (lo (2,), hi (2,)) of the SDF grid."""
    h, w = np.shape(sdf.values)
    res = float(sdf.resolution)
    ox, oy, yaw = (float(v) for v in np.asarray(sdf.origin))
    gx = np.array([0.0, w * res, w * res, 0.0])
    gy = np.array([0.0, 0.0, h * res, h * res])
    c, s = np.cos(yaw), np.sin(yaw)
    xs, ys = ox + c * gx - s * gy, oy + s * gx + c * gy
    return np.array([xs.min(), ys.min()]), np.array([xs.max(), ys.max()])


class _StepResult(NamedTuple):
    """Host copy of one controller step (few arrays: one device-to-host transfer each)."""

    command: np.ndarray
    states: np.ndarray
    terms: np.ndarray  # in TERM_NAMES order
    scalars: np.ndarray  # status, clearance, clearance now, cost, safety margin used
    fallback_commands: np.ndarray  # (3, 2) first commands of brake, rotate left, rotate right
    fallback_safe: np.ndarray  # (3,) bool
    via: np.ndarray


@partial(jax.jit, static_argnames=("settings", "taus", "method"))
def controller_step(
    x0, u_prev, reference, goal, field, lo, hi, moving, weights, mpc_state, key, cycle, *,
    settings, taus, method,
):
    """Via points + :func:`solve_mpc`'s solve in one jit call (one dispatch per cycle).

    Public export hook: together with :func:`jaxwheel.control.cost.pack_sdf` this is the whole
    per-cycle array program of :class:`SlerpMPCController`; ``jaxwheel-export`` serialises it
    and the bridge passes the loaded artifact's programs as the controller's ``step`` / ``pack``.
    """
    problem = build_problem(x0, u_prev, reference, goal, field, lo, hi, moving, weights,
                            settings=settings, taus=taus, method=method)
    result, new_state = _solve(problem, mpc_state, jax.random.fold_in(key, cycle), settings)
    scalars = jnp.stack([
        result.status.astype(result.cost.dtype), result.clearance, result.clearance_now,
        result.cost, problem.margins[1].astype(result.cost.dtype),
    ])
    out = (
        result.command,
        result.states,
        jnp.stack([result.terms[k] for k in TERM_NAMES]),
        scalars,
        result.fallback_controls[:, 0],
        result.fallback_safe,
        problem.via_poses,
    )
    return out, new_state


class SlerpMPCController(Supervisor):
    """The paper's local controller: dual-quaternion via points + multi-start gradient MPC, its
    step supervised by the shared :class:`~jaxwheel.control.supervisor.Supervisor`.

    ``step`` and ``pack`` are the compiled per-cycle programs: ``step(x0, u_prev, reference,
    goal, field, lo, hi, moving, weights, mpc_state, key, cycle) -> (outputs, new_state)`` and
    ``pack(sdf) -> ObstacleField``. By default the jitted :func:`controller_step` (with this
    controller's :attr:`step_static` arguments bound) and :func:`~jaxwheel.control.cost.pack_sdf`;
    the bridge passes the exported artifact's programs instead.
    """

    name = "slerp_mpc"

    def __init__(self, cfg: ControllerConfig, robot: WheelchairParams, dt: float | None = None,
                 *, step: Callable | None = None, pack: Callable | None = None):
        super().__init__(robot, float(cfg.dt if dt is None else dt), cfg.goal, cfg.recovery)
        self.cfg = cfg
        self.settings = MPCSettings.from_config(cfg, robot)
        self._taus = tuple(float(t) for t in cfg.via.taus)
        # The static arguments of controller_step (baked into an exported step program).
        self.step_static = dict(settings=self.settings, taus=self._taus, method=cfg.via.method)
        self.step_fn = step if step is not None else partial(controller_step, **self.step_static)
        self.pack_fn = pack if pack is not None else pack_sdf
        self.weights = switched_weights(CostWeights.from_config(cfg.weights), cfg.cost.terms)
        scale = cfg.recovery.gamma_scale
        self.relaxed_weights = self.weights._replace(
            gamma=self.weights.gamma * scale, via_heading=self.weights.via_heading * scale
        )
        self._lo = np.array([robot.v_min, robot.w_min])
        self._hi = np.array([robot.v_max, robot.w_max])
        self._no_moving = MovingObstacles(
            centres=jnp.zeros((cfg.cost.max_moving_obstacles, cfg.horizon + 1, 2), jnp.float32),
            radii=jnp.zeros((cfg.cost.max_moving_obstacles,), jnp.float32),
            mask=jnp.zeros((cfg.cost.max_moving_obstacles,), jnp.float32),
        )
        self._sdf_bounds = (np.full(2, -np.inf), np.full(2, np.inf))
        self._prepared: tuple[np.ndarray, PreparedPath] | None = None  # (goal, this plan's)
        self.reset()

    # --- state ----------------------------------------------------------------------------

    def _reset_step(self) -> None:
        """Forget the warm start and the final-turn latch."""
        self.mpc_state = init_state(self.cfg.horizon)
        self.key = jax.random.PRNGKey(self.cfg.solver.seed)
        self.turning = False  # final turn at the goal (see reference.turn_at_goal)

    def set_plan(self, path) -> None:
        super().set_plan(path)
        self._prepared = None

    # --- helpers --------------------------------------------------------------------------

    def _pack(self, sdf: SignedDistanceField) -> ObstacleField:
        self._sdf_bounds = sdf_extent(sdf)
        # float32 device arrays first: the exported pack program takes exactly these.
        return self.pack_fn(SignedDistanceField(
            values=to_device(sdf.values, jnp.float32),
            origin=to_device(sdf.origin, jnp.float32),
            resolution=to_device(sdf.resolution, jnp.float32),
        ))

    def _prepared_path(self, pose: np.ndarray, goal: np.ndarray) -> PreparedPath:
        """The reference's pose-independent work on the plan, done once per plan and goal."""
        if not len(self.plan):  # pose -> goal: depends on the pose, not kept
            return prepare_path(self.plan, pose, goal,
                                goal_heading=not self.cfg.reference.turn_at_goal,
                                smoothing_m=self.cfg.reference.path_smoothing_m,
                                start_wiggle=self._start_wiggle())
        # (the goal is compared, 3 numbers: a caller may move it without a new plan)
        if self._prepared is None or not np.array_equal(self._prepared[0], goal):
            self._prepared = (goal.copy(), prepare_path(
                self.plan, pose, goal, goal_heading=not self.cfg.reference.turn_at_goal,
                smoothing_m=self.cfg.reference.path_smoothing_m,
                start_wiggle=self._start_wiggle()))
        return self._prepared[1]

    def _start_wiggle(self) -> tuple[float, float]:
        r = self.cfg.reference
        return (r.start_wiggle_m, r.start_wiggle_rad)

    def _moving(self, inp: ControlInput, pose: np.ndarray) -> MovingObstacles:
        if inp.obstacle_centres is None or len(inp.obstacle_centres) == 0:
            return self._no_moving
        kmax, steps = self.cfg.cost.max_moving_obstacles, self.cfg.horizon + 1
        centres = np.asarray(inp.obstacle_centres, dtype=float).reshape(
            len(inp.obstacle_centres), -1, 2
        )
        radii = np.broadcast_to(np.asarray(inp.obstacle_radii, dtype=float), centres.shape[:1])
        if centres.shape[0] > kmax:  # keep the nearest now
            order = np.argsort(np.hypot(*(centres[:, 0] - pose[:2]).T))[:kmax]
            centres, radii = centres[order], radii[order]
        if centres.shape[1] >= steps:
            centres = centres[:, :steps]
        else:  # hold the last predicted position
            pad = np.repeat(centres[:, -1:], steps - centres.shape[1], axis=1)
            centres = np.concatenate([centres, pad], axis=1)
        k = centres.shape[0]
        out_c = np.zeros((kmax, steps, 2))
        out_r = np.zeros(kmax)
        mask = np.zeros(kmax)
        out_c[:k], out_r[:k], mask[:k] = centres, radii, 1.0
        return MovingObstacles(
            centres=jnp.asarray(out_c, jnp.float32),
            radii=jnp.asarray(out_r, jnp.float32),
            mask=jnp.asarray(mask, jnp.float32),
        )

    def _window(self, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        half = self.cfg.cost.local_window_half_size
        keep = self.cfg.cost.state_bounds_margin + 0.05  # the current pose is always inside
        lo = np.minimum(np.maximum(pose[:2] - half, self._sdf_bounds[0]), pose[:2] - keep)
        hi = np.maximum(np.minimum(pose[:2] + half, self._sdf_bounds[1]), pose[:2] + keep)
        return lo, hi

    def _u_prev(self, velocity) -> np.ndarray:
        """The previous command (the measured velocity before the first one), in the bounds."""
        previous = self.last_command if self.last_command is not None else velocity
        return self._in_bounds(np.reshape(previous, 2))

    def _in_bounds(self, command) -> np.ndarray:
        """A solver command as float64 in the input bounds (float32 bounds can differ from the
        float64 ones in the last bit)."""
        # (np.minimum/np.maximum: np.clip's overhead is ~10 us on two numbers)
        return np.minimum(np.maximum(np.asarray(command, dtype=float), self._lo), self._hi)

    def _step_inputs(self, inp: ControlInput, pose: np.ndarray, goal: np.ndarray, ref,
                     field: ObstacleField) -> tuple:
        """The arrays :func:`build_problem` takes for this cycle, as ``controller_step`` gets
        them (float32): pose, previous command, reference, goal, field, window, moving
        obstacles and the (relaxed while recovering) weights."""
        f32 = np.float32
        lo, hi = self._window(pose)
        weights = self.relaxed_weights if self.recovery.active else self.weights
        return (pose.astype(f32), self._u_prev(inp.velocity).astype(f32),
                ref.poses.astype(f32), goal.astype(f32), field, lo.astype(f32),
                hi.astype(f32), self._moving(inp, pose), weights)

    def _final_turn(self, pose: np.ndarray, goal: np.ndarray) -> bool:
        """This cycle's final-turn latch (:func:`final_turn`) from the last one's."""
        dist_goal = math.hypot(float(goal[0] - pose[0]), float(goal[1] - pose[1]))
        return bool(final_turn(self.turning, dist_goal, self.cfg.goal.tolerance_xy,
                               self.cfg.reference.turn_release_distance))

    def _reference(self, pose: np.ndarray, goal: np.ndarray, turning: bool):
        return cycle_reference(self.cfg, self.robot, self._prepared_path(pose, goal),
                               pose, goal, turning)

    def cycle_problem(self, inp: ControlInput) -> MPCProblem:
        """The MPC problem the next ``compute(inp)`` solves (same reference, final turn, window,
        weights, through the same :func:`build_problem`), without changing the controller's
        state: the problems the benchmarks record and the Ipopt cross-check solves."""
        pose = np.asarray(inp.pose, dtype=float).reshape(3)
        goal = np.asarray(inp.goal, dtype=float).reshape(3)
        field = self.obstacle_field(inp.sdf)
        ref = self._reference(pose, goal, self._final_turn(pose, goal))
        return _build_problem(*self._step_inputs(inp, pose, goal, ref, field),
                              settings=self.settings, taus=self._taus,
                              method=self.cfg.via.method)

    # --- the step and its recovery (the Supervisor's hooks) ---------------------------------

    def _control(self, inp: ControlInput, pose: np.ndarray, goal: np.ndarray,
                 field: ObstacleField) -> StepOutcome:
        """Reference (the goal pose while turning at the goal), one compiled step with the via
        weights relaxed while recovering, and the safety layer's verdict."""
        self.turning = self._final_turn(pose, goal)
        ref = self._reference(pose, goal, self.turning)
        progress = progress_measure(
            ref.remaining, wrap(float(ref.poses[min(self.cfg.horizon, 1), 2] - pose[2])))
        recovering = self.recovery.active
        step_out, new_state = self.step_fn(
            *self._step_inputs(inp, pose, goal, ref, field), self.mpc_state, self.key,
            np.int32(self.cycle))
        result = _StepResult(*to_host(step_out))
        status = int(result.scalars[0])
        outputs = dict(
            prediction=np.asarray(result.states, dtype=float),
            via_points=np.asarray(result.via, dtype=float),
            reference=ref.poses,
            cost_terms=dict(zip(TERM_NAMES, result.terms.astype(float).tolist(), strict=True)),
        )
        if status == STATUS_CODES["nan"]:
            return StepOutcome(np.zeros(2), False, progress, nan=True, outputs=outputs,
                               message="the solver returned non-finite numbers")
        self.mpc_state = new_state
        if status == STATUS_CODES["ok"]:
            message = "recovering: relaxed via weights" if recovering else ""
        else:  # the margin used: near the goal it is capped at the goal's own clearance
            message = (f"predicted clearance {float(result.scalars[1]):.3f} m < "
                       f"{float(result.scalars[4]):.3f} m within {self.cfg.safety.horizon_s:g} s")
        return StepOutcome(
            self._in_bounds(result.command), status == STATUS_CODES["ok"], progress,
            status=STATUS_RECOVERING if recovering else STATUS_OK, message=message,
            outputs=outputs, fallback=(result, ref, pose),
        )

    def _fallback(self, step: StepOutcome, outputs: dict) -> tuple[np.ndarray, str] | None:
        """Once (nearly) stopped after a repeated failure: rotate in place towards the
        reference heading where the step found that rotation collision-free."""
        result, ref, pose = step.fallback
        if (abs(self.previous_command[0]) > _STOPPED_SPEED or self.recovery.failed_cycles <= 1
                or not np.any(result.fallback_safe[1:])):
            return None
        towards = float(wrap(ref.poses[-1, 2] - pose[2]))
        order = (1, 2) if towards >= 0 else (2, 1)
        pick = next(i for i in order if result.fallback_safe[i])
        outputs["prediction"] = None
        return self._in_bounds(result.fallback_commands[pick]), "rotating in place"

    def _on_brake(self, outputs: dict) -> None:
        outputs["prediction"] = None  # the solver's prediction was unsafe: not the plan
        self.mpc_state = init_state(self.cfg.horizon)

    def _on_stop(self) -> None:
        self.mpc_state = init_state(self.cfg.horizon)


_build_problem = jax.jit(build_problem, static_argnames=("settings", "taus", "method"))


@register_controller("slerp_mpc")
def _make_slerp_mpc(cfg: ControllerConfig, robot: WheelchairParams, dt: float) -> LocalController:
    return SlerpMPCController(cfg, robot, dt)
