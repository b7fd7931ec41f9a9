"""The simulated chair: a unicycle behind a lagging, acceleration-limited drive, with odometry.

One control period is ``substeps`` physics steps of length h = dt / substeps. Each physics step:

1. the command is clipped to the robot's input box;
2. the drive velocity follows it with a first-order lag (time constants tau_v, tau_w), its change
   clipped to a_max * h and alpha_max * h;
3. inside a disturbance zone, a jolt (a short random velocity offset) starts every period;
4. the true pose follows the exact unicycle arc of drive velocity + jolt;
5. odometry integrates the same velocity seen through multiplicative noise plus a yaw-rate bias.

Everything is a pure JAX function of (params, state, command, key); :func:`make_chair_step`
returns it jitted, compiled once per ``(substeps, localization)`` and reused across episodes
(zones are padded to :data:`MAX_ZONES` so their number does not change the shape).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxwheel.errors import ConfigError
from jaxwheel.robot import WheelchairParams, unicycle_step, wrap_angle
from jaxwheel.sim.config import ChairConfig, DisturbanceZone

MAX_ZONES = 8


class ChairParams(NamedTuple):
    """Numbers of the drive and the disturbance zones (a pytree of arrays)."""

    v_limits: jax.Array  # (2,) v_min, v_max
    w_limits: jax.Array  # (2,) w_min, w_max
    accel_limits: jax.Array  # (2,) a_max, alpha_max
    tau: jax.Array  # (2,) tau_v, tau_w
    odom_noise: jax.Array  # (2,) std of multiplicative v, w noise
    odom_w_drift: jax.Array  # () rad/s
    slam_noise: jax.Array  # (2,) xy, theta std
    zone_boxes: jax.Array  # (Z, 4) x_min, x_max, y_min, y_max (inactive: x_min > x_max)
    zone_std: jax.Array  # (Z, 2) v, w jolt std
    zone_period: jax.Array  # (Z,) s between jolt starts
    zone_duration: jax.Array  # (Z,) s


class ChairState(NamedTuple):
    pose: jax.Array  # (3,) true pose
    drive: jax.Array  # (2,) drive velocity (without jolt)
    odom_pose: jax.Array  # (3,) dead-reckoned pose (odom frame = map frame at the start)
    jolt: jax.Array  # (2,) current jolt offset
    jolt_left: jax.Array  # () seconds the current jolt still lasts
    since_jolt: jax.Array  # () seconds since the last jolt started


class ChairStep(NamedTuple):
    """What a control period produced besides the new state."""

    velocity_true: jax.Array  # (2,) actual v, w at the end of the period
    velocity_measured: jax.Array  # (2,) odometry's v, w
    pose_estimate: jax.Array  # (3,) the controller's pose


def chair_params(
    robot: WheelchairParams, cfg: ChairConfig, zones: list[DisturbanceZone] | tuple = ()
) -> ChairParams:
    if len(zones) > MAX_ZONES:
        raise ConfigError(f"sim.disturbances: at most {MAX_ZONES} zones, got {len(zones)}")
    boxes = np.tile(np.array([1.0, -1.0, 1.0, -1.0]), (MAX_ZONES, 1))
    std = np.zeros((MAX_ZONES, 2))
    period = np.ones(MAX_ZONES)
    duration = np.zeros(MAX_ZONES)
    for i, z in enumerate(zones):
        boxes[i] = (z.x_min, z.x_max, z.y_min, z.y_max)
        std[i] = (z.v_jolt_std, z.w_jolt_std)
        period[i] = z.period_s
        duration[i] = z.duration_s
    f = jnp.float32
    return ChairParams(
        v_limits=jnp.asarray([robot.v_min, robot.v_max], f),
        w_limits=jnp.asarray([robot.w_min, robot.w_max], f),
        accel_limits=jnp.asarray([robot.a_max, robot.alpha_max], f),
        tau=jnp.asarray([cfg.tau_v, cfg.tau_w], f),
        odom_noise=jnp.asarray([cfg.odom_v_noise, cfg.odom_w_noise], f),
        odom_w_drift=jnp.asarray(cfg.odom_w_drift, f),
        slam_noise=jnp.asarray([cfg.slam_xy_noise, cfg.slam_theta_noise], f),
        zone_boxes=jnp.asarray(boxes, f),
        zone_std=jnp.asarray(std, f),
        zone_period=jnp.asarray(period, f),
        zone_duration=jnp.asarray(duration, f),
    )


def initial_state(pose: np.ndarray) -> ChairState:
    pose = jnp.asarray(pose, jnp.float32)
    z2 = jnp.zeros(2, jnp.float32)
    return ChairState(
        pose=pose,
        drive=z2,
        odom_pose=pose,
        jolt=z2,
        jolt_left=jnp.zeros((), jnp.float32),
        since_jolt=jnp.asarray(1e6, jnp.float32),
    )


def _physics_substep(params: ChairParams, state: ChairState, command: jax.Array, key: jax.Array, h):
    k_jolt, k_odom = jax.random.split(key)
    lo = jnp.stack([params.v_limits[0], params.w_limits[0]])
    hi = jnp.stack([params.v_limits[1], params.w_limits[1]])
    target = jnp.clip(command, lo, hi)
    # Exact first-order lag over h (tau = 0: follow at once), then the acceleration limit.
    gain = jnp.where(params.tau > 0, -jnp.expm1(-h / jnp.maximum(params.tau, 1e-9)), 1.0)
    change = jnp.clip(gain * (target - state.drive), -params.accel_limits * h, params.accel_limits * h)
    drive = state.drive + change

    # Disturbance zones: a jolt starts while the rotation centre is inside a zone.
    x, y = state.pose[0], state.pose[1]
    b = params.zone_boxes
    inside = (x >= b[:, 0]) & (x <= b[:, 1]) & (y >= b[:, 2]) & (y <= b[:, 3])
    zone = jnp.argmax(inside)
    in_zone = jnp.any(inside)
    start = in_zone & (state.since_jolt >= params.zone_period[zone])
    new_jolt = jax.random.normal(k_jolt, (2,)) * params.zone_std[zone]
    jolt = jnp.where(start, new_jolt, state.jolt)
    jolt_left = jnp.where(start, params.zone_duration[zone], state.jolt_left) - h
    jolt = jnp.where(jolt_left > 0, jolt, 0.0)

    velocity = drive + jolt
    pose = unicycle_step(state.pose, velocity, h)
    noise = 1.0 + params.odom_noise * jax.random.normal(k_odom, (2,))
    measured = velocity * noise + jnp.stack([0.0, params.odom_w_drift])
    odom_pose = unicycle_step(state.odom_pose, measured, h)
    since = jnp.where(start, 0.0, state.since_jolt) + h
    new = ChairState(
        pose=pose,
        drive=drive,
        odom_pose=odom_pose,
        jolt=jolt,
        jolt_left=jnp.maximum(jolt_left, 0.0),
        since_jolt=since,
    )
    return new, (velocity, measured)


def chair_step(
    params: ChairParams,
    state: ChairState,
    command: jax.Array,
    key: jax.Array,
    dt: float,
    substeps: int,
    localization: str = "slam",
) -> tuple[ChairState, ChairStep]:
    """Advance the chair by one control period ``dt`` under a constant command (v, w)."""
    h = dt / substeps
    command = jnp.asarray(command, jnp.float32)
    k_sub, k_loc = jax.random.split(key)

    def body(s, k):
        return _physics_substep(params, s, command, k, h)

    state, (velocity, measured) = jax.lax.scan(body, state, jax.random.split(k_sub, substeps))
    if localization == "odom":
        estimate = state.odom_pose
    else:
        noise = jax.random.normal(k_loc, (3,)) * jnp.stack(
            [params.slam_noise[0], params.slam_noise[0], params.slam_noise[1]]
        )
        estimate = state.pose + noise
        estimate = estimate.at[2].set(wrap_angle(estimate[2]))
    return state, ChairStep(velocity[-1], jnp.mean(measured, axis=0), estimate)


_COMPILED: dict[tuple, object] = {}


def make_chair_step(dt: float, substeps: int, localization: str = "slam"):
    """``step(params, state, command, key) -> (state, ChairStep)``, jitted and cached."""
    key = (float(dt), int(substeps), localization)
    if key not in _COMPILED:

        def step(params, state, command, rng):
            return chair_step(params, state, command, rng, dt, substeps, localization)

        _COMPILED[key] = jax.jit(step)
    return _COMPILED[key]
