"""Safety checks of predicted motions and the braking law (pure functions).

A prediction is *safe* when the footprint circles keep at least ``safety_margin`` of clearance
from the static obstacles (signed distance field) and from the predicted moving discs at every
step of the first ``safety_steps`` steps. When the robot already starts closer than the margin
(squeezing through a door), a motion is accepted if it never gets closer than the current
clearance minus ``slack`` and never touches (clearance >= 0): otherwise no motion at all would be
allowed next to a wall.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxwheel.control.cost import (
    CostSettings,
    MovingObstacles,
    ObstacleField,
    footprint_clearance,
    moving_clearance,
)


def pose_clearance(
    field: ObstacleField, moving: MovingObstacles, states: jax.Array, settings: CostSettings
) -> jax.Array:
    """Smallest clearance (m) of the footprint at poses (..., T, 3) over circles -> (..., T)."""
    static = jnp.min(footprint_clearance(field, states, settings), axis=-1)
    big = jnp.asarray(jnp.inf, static.dtype)
    mov = moving_clearance(states, moving._replace(centres=moving.centres[:, : states.shape[-2]]),
                           settings)
    mov = jnp.where(moving.mask > 0, mov, big)
    return jnp.minimum(static, jnp.min(mov, axis=(-2, -1)))


def required_clearance(clearance_now: jax.Array, margin: float, slack: float) -> jax.Array:
    """Clearance a prediction must keep: the margin, or (if already closer) no worse than now."""
    return jnp.maximum(jnp.minimum(margin, clearance_now - slack), 0.0)


def check_predictions(
    field: ObstacleField,
    moving: MovingObstacles,
    states: jax.Array,
    settings: CostSettings,
    steps: int,
    margin: float,
    slack: float,
):
    """For predictions (..., N+1, 3): (safe (...,) bool, min clearance over steps 1..steps,
    clearance now)."""
    window = states[..., : steps + 1, :]
    clear = pose_clearance(field, moving, window, settings)
    now = clear[..., 0]
    future = jnp.min(clear[..., 1:], axis=-1)
    safe = jnp.isfinite(future) & (future >= required_clearance(now, margin, slack))
    return safe, future, now


def brake_command(velocity, a_max: float, alpha_max: float, period: float) -> np.ndarray:
    """The next command towards standing still under the acceleration limits (numpy)."""
    v, w = float(velocity[0]), float(velocity[1])
    dv, dw = a_max * period, alpha_max * period
    return np.array(
        [np.sign(v) * max(abs(v) - dv, 0.0), np.sign(w) * max(abs(w) - dw, 0.0)], dtype=float
    )
