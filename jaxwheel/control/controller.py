"""The SLERP-MPC local controller (``LocalController``) and the controller registry.

``make_controller(cfg, robot, dt)`` builds the controller registered under ``cfg.name``
(baselines register theirs with :func:`register_controller`). ``dt`` is the control period (s)
at which ``compute`` is called; it sets the braking law and the clock of the stuck detector.

One cycle of :class:`SlerpMPCController`:

1. Non-finite numbers anywhere in the input -> zero command, status ``nan`` (never raises).
2. After a safe stop the command stays zero until ``reset()`` (a new goal).
3. Within the goal tolerances -> zero command, status ``arrived``.
4. Reference (:mod:`reference`), via points (:mod:`via_points`), one ``solve_mpc``. With
   ``turn_at_goal`` the reference follows the path's own heading up to the goal; once within
   ``goal_tolerance_xy`` the reference is the goal pose (turn in place to the goal heading) until
   the chair is ``turn_release_distance`` away again (hysteresis against pose noise).
5. Safety layer: a solution is used only if its prediction keeps the footprint clear by
   ``safety_margin`` over ``safety_horizon_s`` (:mod:`safety`). Otherwise the cycle *fails*: the
   command brakes within the acceleration limits (status ``infeasible``) and the next cycles
   recover: the via weights are relaxed (x ``recovery_gamma_scale``), the planner is asked to
   replan (``request_replan``), and once the chair has (nearly) stopped it rotates in place towards
   the reference if that rotation is collision-free (status ``recovering``). A chair that makes no
   progress for ``stuck_time_s`` (blocked, walled off) also counts as failing. After
   ``max_recovery_cycles`` failed cycles without ``recovery_hold_cycles`` good cycles in between,
   the controller reports ``safe_stop``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxwheel.control.config import ControllerConfig
from jaxwheel.control.cost import (
    TERM_NAMES,
    CostSettings,
    CostWeights,
    MovingObstacles,
    MPCProblem,
    ObstacleField,
    pack_sdf,
)
from jaxwheel.control.interface import (
    STATUS_ARRIVED,
    STATUS_INFEASIBLE,
    STATUS_NAN,
    STATUS_OK,
    STATUS_RECOVERING,
    STATUS_STOPPED,
    ControlInput,
    ControlOutput,
    LocalController,
    stop_output,
    to_host,
)
from jaxwheel.control.mpc import (
    STATUS_CODES,
    MPCSettings,
    _solve,
    goal_margins,
    init_state,
)
from jaxwheel.control.reference import PreparedPath, build_reference, prepare_path, wrap
from jaxwheel.control.safety import brake_command
from jaxwheel.control.via_points import via_points, via_steps
from jaxwheel.errors import ConfigError
from jaxwheel.maps.sdf import SignedDistanceField, to_device
from jaxwheel.robot import WheelchairParams, footprint_circles

ControllerFactory = Callable[[ControllerConfig, WheelchairParams, float], LocalController]
_REGISTRY: dict[str, ControllerFactory] = {}

# Rotation-in-place recovery starts once the chair is this slow (m/s).
_STOPPED_SPEED = 0.02
# Progress metric of the stuck detector: remaining path (m) + this times the heading error (rad).
_HEADING_PROGRESS_M_PER_RAD = 0.5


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


def mpc_settings(cfg: ControllerConfig, robot: WheelchairParams) -> MPCSettings:
    """Static solver settings from the controller and robot configs."""
    centres, radius = footprint_circles(robot)
    cost = CostSettings(
        dt=float(cfg.dt),
        via_steps=via_steps(cfg.via_taus, cfg.horizon),
        circle_offsets=tuple((float(x), float(y)) for x, y in np.asarray(centres)),
        circle_radius=float(radius),
        obstacle_margin=float(cfg.obstacle_margin),
        moving_margin=float(cfg.moving_obstacle_margin),
        bounds_margin=float(cfg.state_bounds_margin),
        w_abs_max=float(max(abs(robot.w_min), abs(robot.w_max))),
    )
    return MPCSettings(
        cost=cost,
        horizon=int(cfg.horizon),
        v_min=float(robot.v_min),
        v_max=float(robot.v_max),
        w_min=float(robot.w_min),
        w_max=float(robot.w_max),
        dv_max=float(robot.a_max * cfg.dt) if cfg.use_accel_limits else None,
        dw_max=float(robot.alpha_max * cfg.dt) if cfg.use_accel_limits else None,
        n_samples=int(cfg.n_samples),
        n_refine=int(cfg.n_refine),
        n_iters=int(cfg.n_iters),
        learning_rate=float(cfg.learning_rate),
        optimizer=str(cfg.optimizer),
        lbfgs_memory=int(cfg.lbfgs_memory),
        lbfgs_form=str(cfg.lbfgs_form),
        lbfgs_steps=tuple(float(a) for a in cfg.lbfgs_step_sizes),
        refine_tanh_max=float(cfg.refine_tanh_max),
        refine_tol=float(cfg.refine_tol),
        refine_prune=float(cfg.refine_prune),
        refine_keep=int(cfg.refine_keep),
        refine_keep_after=int(cfg.refine_keep_after),
        n_iters_warm=int(cfg.n_iters_warm) if cfg.n_iters_warm > 0 else None,
        sample_std_v=float(cfg.sample_std_v),
        sample_std_w=float(cfg.sample_std_w),
        sample_knots=int(cfg.sample_knots),
        safety_steps=int(cfg.safety_steps),
        safety_margin=float(cfg.safety_margin),
        safety_escape_slack=float(cfg.safety_escape_slack),
        goal_margin_radius=float(cfg.goal_margin_radius),
        goal_margin_slack=float(cfg.goal_margin_slack),
    )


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


def _finite(*arrays) -> bool:
    for a in arrays:
        if a is None:
            continue
        a = np.asarray(a, dtype=float)
        if not np.all(np.isfinite(a)):
            return False
    return True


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
    and the bridge routes the controller's calls to the loaded artifact.
    """
    via, via_mask = via_points(x0, reference[-1], taus, method)
    problem = MPCProblem(
        x0=x0, u_prev=u_prev, reference=reference, via_poses=via, via_mask=via_mask,
        field=field, state_lo=lo, state_hi=hi, moving=moving, weights=weights,
        margins=goal_margins(x0, goal, field, settings),
    )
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
        via,
    )
    return out, new_state


class SlerpMPCController:
    """The paper's local controller: dual-quaternion via points + multi-start gradient MPC."""

    name = "slerp_mpc"

    def __init__(self, cfg: ControllerConfig, robot: WheelchairParams, dt: float | None = None):
        self.cfg = cfg
        self.robot = robot
        self.period = float(cfg.dt if dt is None else dt)
        self.settings = mpc_settings(cfg, robot)
        self.weights = CostWeights.from_config(cfg.weights)
        scale = cfg.recovery_gamma_scale
        self.relaxed_weights = self.weights._replace(
            gamma=self.weights.gamma * scale, via_heading=self.weights.via_heading * scale
        )
        self._via = jax.jit(
            partial(via_points, taus=tuple(cfg.via_taus), method=cfg.via_method)
        )
        self._lo = np.array([robot.v_min, robot.w_min])
        self._hi = np.array([robot.v_max, robot.w_max])
        self._no_moving = MovingObstacles(
            centres=jnp.zeros((cfg.max_moving_obstacles, cfg.horizon + 1, 2), jnp.float32),
            radii=jnp.zeros((cfg.max_moving_obstacles,), jnp.float32),
            mask=jnp.zeros((cfg.max_moving_obstacles,), jnp.float32),
        )
        self._sdf_ref: SignedDistanceField | None = None
        self._field: ObstacleField | None = None
        self._sdf_ok = True
        self._sdf_bounds = (np.full(2, -np.inf), np.full(2, np.inf))
        self._path_cache: tuple[np.ndarray, np.ndarray, PreparedPath] | None = None
        self.reset()

    # --- state ----------------------------------------------------------------------------

    def reset(self) -> None:
        """Forget warm start, recovery and stuck state (called on every new goal)."""
        self.mpc_state = init_state(self.cfg.horizon)
        self.key = jax.random.PRNGKey(self.cfg.seed)
        self.cycle = 0
        self.last_command: np.ndarray | None = None
        self.failed_cycles = 0
        self.recovery_left = 0
        self.stopped = False
        self.stop_reason = ""
        self.turning = False  # final turn at the goal (see turn_at_goal)
        self._best_progress = np.inf
        self._best_progress_time = 0.0

    # --- helpers --------------------------------------------------------------------------

    def obstacle_field(self, sdf: SignedDistanceField) -> ObstacleField:
        if sdf is not self._sdf_ref:
            values = np.asarray(sdf.values)
            self._sdf_ok = bool(np.all(np.isfinite(values))) and _finite(
                sdf.origin, sdf.resolution
            )
            # float32 device arrays first: the exported pack program takes exactly these.
            self._field = pack_sdf(SignedDistanceField(
                values=to_device(sdf.values, jnp.float32),
                origin=to_device(sdf.origin, jnp.float32),
                resolution=to_device(sdf.resolution, jnp.float32),
            ))
            self._sdf_bounds = sdf_extent(sdf)
            self._sdf_ref = sdf
        return self._field

    def _prepared_path(self, path, pose: np.ndarray, goal: np.ndarray) -> PreparedPath:
        """The reference's pose-independent work on ``path``, redone only when the path or the
        goal changes (compared by value: a caller may refill one array)."""
        path = np.asarray(path, dtype=float).reshape(-1, 3)
        cached = self._path_cache
        if (cached is not None and len(path) and cached[0].shape == path.shape
                and np.array_equal(cached[0], path) and np.array_equal(cached[1], goal)):
            return cached[2]
        prepared = prepare_path(path, pose, goal, goal_heading=not self.cfg.turn_at_goal)
        # (An empty path depends on the pose: pose -> goal; not kept.)
        self._path_cache = (path.copy(), goal.copy(), prepared) if len(path) else None
        return prepared

    def _moving(self, inp: ControlInput, pose: np.ndarray) -> MovingObstacles:
        if inp.obstacle_centres is None or len(inp.obstacle_centres) == 0:
            return self._no_moving
        kmax, steps = self.cfg.max_moving_obstacles, self.cfg.horizon + 1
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
        half = self.cfg.local_window_half_size
        keep = self.cfg.state_bounds_margin + 0.05  # the current pose is always inside
        lo = np.minimum(np.maximum(pose[:2] - half, self._sdf_bounds[0]), pose[:2] - keep)
        hi = np.maximum(np.minimum(pose[:2] + half, self._sdf_bounds[1]), pose[:2] + keep)
        return lo, hi

    def _fail(self, reason: str) -> bool:
        """Count a failed cycle; True when it is time for a safe stop."""
        self.failed_cycles += 1
        self.recovery_left = self.cfg.recovery_hold_cycles
        if self.failed_cycles > self.cfg.max_recovery_cycles:
            self.stopped = True
            self.stop_reason = (
                f"safe stop after {self.failed_cycles} failed cycles: {reason}; "
                "send a new goal to restart"
            )
        return self.stopped

    def _u_prev(self, velocity) -> np.ndarray:
        """The previous command (the measured velocity before the first one), in the bounds."""
        previous = self.last_command if self.last_command is not None else velocity
        return self._in_bounds(np.reshape(previous, 2))

    def _in_bounds(self, command) -> np.ndarray:
        """A solver command as float64 in the input bounds (float32 bounds can differ from the
        float64 ones in the last bit)."""
        # (np.minimum/np.maximum: np.clip's overhead is ~10 us on two numbers)
        return np.minimum(np.maximum(np.asarray(command, dtype=float), self._lo), self._hi)

    def _stop(self, status: str, message: str, **extra) -> ControlOutput:
        self.last_command = np.zeros(2)
        self.mpc_state = init_state(self.cfg.horizon)
        out = stop_output(status, message)
        for k, v in extra.items():
            setattr(out, k, v)
        return out

    def build_problem(
        self,
        pose: np.ndarray,
        velocity: np.ndarray,
        ref,
        field: ObstacleField,
        inp: ControlInput | None = None,
        relaxed: bool = False,
    ) -> tuple[MPCProblem, jax.Array]:
        """The MPC problem of one cycle (also used by benchmarks and the Ipopt cross-check)."""
        pose_j = jnp.asarray(pose, jnp.float32)
        ref_j = jnp.asarray(ref.poses, jnp.float32)
        via, via_mask = self._via(pose_j, ref_j[-1])
        u_prev = self._u_prev(velocity)
        lo, hi = self._window(np.asarray(pose, dtype=float))
        moving = self._no_moving if inp is None else self._moving(inp, pose)
        problem = MPCProblem(
            x0=pose_j,
            u_prev=jnp.asarray(u_prev, jnp.float32),
            reference=ref_j,
            via_poses=via,
            via_mask=via_mask,
            field=field,
            state_lo=jnp.asarray(lo, jnp.float32),
            state_hi=jnp.asarray(hi, jnp.float32),
            moving=moving,
            weights=self.relaxed_weights if relaxed else self.weights,
        )
        return problem, via

    # --- the cycle ------------------------------------------------------------------------

    def compute(self, inp: ControlInput) -> ControlOutput:
        start = time.perf_counter()
        try:
            out = self._compute(inp)
        except (FloatingPointError, OverflowError) as exc:  # numeric trouble: stop, not raise
            out = self._stop(STATUS_NAN, f"numeric error: {exc}")
        out.solve_ms = 1e3 * (time.perf_counter() - start)
        return out

    def _compute(self, inp: ControlInput) -> ControlOutput:
        cfg = self.cfg
        self.cycle += 1
        now = self.cycle * self.period
        if not _finite(inp.pose, inp.velocity, inp.path, inp.goal, inp.time,
                       inp.obstacle_centres, inp.obstacle_radii):
            return self._stop(STATUS_NAN, "non-finite number in the controller input")
        pose = np.asarray(inp.pose, dtype=float).reshape(3)
        goal = np.asarray(inp.goal, dtype=float).reshape(3)
        field = self.obstacle_field(inp.sdf)
        if not self._sdf_ok:
            return self._stop(STATUS_NAN, "non-finite value in the signed distance field")
        if self.stopped:
            return self._stop(STATUS_STOPPED, self.stop_reason)

        # (math on Python floats: numpy's per-call overhead is ~5 us on a scalar)
        dist_goal = math.hypot(float(goal[0] - pose[0]), float(goal[1] - pose[1]))
        heading_err = abs(wrap(float(goal[2] - pose[2])))
        last = self.last_command if self.last_command is not None else np.zeros(2)
        # Arrived when within tolerance and slow enough to stop within the acceleration limits.
        can_stop = abs(last[0]) <= self.robot.a_max * self.period + 1e-9 and abs(
            last[1]
        ) <= self.robot.alpha_max * self.period + 1e-9
        if (
            dist_goal <= cfg.goal_tolerance_xy
            and heading_err <= cfg.goal_tolerance_theta
            and can_stop
        ):
            return self._stop(
                STATUS_ARRIVED, f"at the goal ({dist_goal:.3f} m, {heading_err:.3f} rad)"
            )

        ref = build_reference(
            self._prepared_path(inp.path, pose, goal), pose, goal, cfg.horizon, cfg.dt,
            cfg.nominal_speed, cfg.goal_decel,
            cfg.heading_blend_distance, goal_heading=not cfg.turn_at_goal,
            reverse_speed=-float(self.robot.v_min), turn_rate=float(self.robot.w_max),
        )
        # In position: only turn to the goal heading (latched until turn_release_distance).
        if dist_goal <= cfg.goal_tolerance_xy:
            self.turning = True
        elif dist_goal > max(cfg.turn_release_distance, cfg.goal_tolerance_xy):
            self.turning = False
        if self.turning:
            ref = ref._replace(poses=np.broadcast_to(goal, ref.poses.shape).copy())

        # Stuck detector: no progress (remaining path + heading error) for stuck_time_s.
        progress = ref.remaining + _HEADING_PROGRESS_M_PER_RAD * abs(
            wrap(float(ref.poses[min(cfg.horizon, 1), 2] - pose[2]))
        )
        if progress < self._best_progress - cfg.stuck_progress_m or self.cycle == 1:
            self._best_progress, self._best_progress_time = progress, now
        stuck = now - self._best_progress_time >= cfg.stuck_time_s

        recovering = self.recovery_left > 0
        u_prev = self._u_prev(inp.velocity)
        lo, hi = self._window(pose)
        f32 = np.float32
        step_out, new_state = controller_step(
            pose.astype(f32),
            u_prev.astype(f32),
            ref.poses.astype(f32),
            goal.astype(f32),
            field,
            lo.astype(f32),
            hi.astype(f32),
            self._moving(inp, pose),
            self.relaxed_weights if recovering else self.weights,
            self.mpc_state,
            self.key,
            np.int32(self.cycle),
            settings=self.settings,
            taus=tuple(float(t) for t in cfg.via_taus),
            method=cfg.via_method,
        )
        result = _StepResult(*to_host(step_out))
        status = int(result.scalars[0])
        common = dict(
            prediction=np.asarray(result.states, dtype=float),
            via_points=np.asarray(result.via, dtype=float),
            reference=ref.poses,
            cost_terms=dict(zip(TERM_NAMES, result.terms.astype(float).tolist(), strict=True)),
        )
        if status == STATUS_CODES["nan"]:
            return self._stop(STATUS_NAN, "the solver returned non-finite numbers", **common)
        self.mpc_state = new_state

        if status == STATUS_CODES["ok"] and not stuck:
            command = self._in_bounds(result.command)
            if recovering:
                self.recovery_left -= 1
                if self.recovery_left == 0:
                    self.failed_cycles = 0
            self.last_command = command
            return ControlOutput(
                command=command,
                status=STATUS_RECOVERING if recovering else STATUS_OK,
                message="" if not recovering else "recovering: relaxed via weights",
                **common,
            )

        # A failed cycle: unsafe prediction, or no progress.
        reason = (
            f"no progress for {cfg.stuck_time_s:g} s"
            if status == STATUS_CODES["ok"]
            else f"predicted clearance {float(result.scalars[1]):.3f} m < "
            f"{float(result.scalars[4]):.3f} m within {cfg.safety_horizon_s:g} s"
            # (the margin used: near the goal it is capped at the goal's own clearance)
        )
        if self._fail(reason):
            return self._stop(STATUS_STOPPED, self.stop_reason, request_replan=True, **common)
        last = self.last_command if self.last_command is not None else np.zeros(2)
        if status == STATUS_CODES["ok"]:  # stuck but safe: keep the solver's (safe) motion
            command = self._in_bounds(result.command)
            out_status = STATUS_RECOVERING
            message = f"recovering: {reason}"
        elif abs(last[0]) <= _STOPPED_SPEED and self.failed_cycles > 1 and np.any(
            result.fallback_safe[1:]
        ):
            # Rotate in place towards the reference heading where that is collision-free.
            towards = float(wrap(ref.poses[-1, 2] - pose[2]))
            order = (1, 2) if towards >= 0 else (2, 1)
            pick = next(i for i in order if result.fallback_safe[i])
            command = self._in_bounds(result.fallback_commands[pick])
            out_status, message = STATUS_RECOVERING, f"recovering: rotating in place ({reason})"
            common["prediction"] = None
        else:
            command = brake_command(last, self.robot.a_max, self.robot.alpha_max, self.period)
            out_status, message = STATUS_INFEASIBLE, f"braking: {reason}"
            common["prediction"] = None  # the solver's prediction was unsafe: not the plan
            self.mpc_state = init_state(cfg.horizon)
        self.last_command = command
        return ControlOutput(
            command=command, status=out_status, request_replan=True, message=message, **common
        )


@register_controller("slerp_mpc")
def _make_slerp_mpc(cfg: ControllerConfig, robot: WheelchairParams, dt: float) -> LocalController:
    return SlerpMPCController(cfg, robot, dt)
