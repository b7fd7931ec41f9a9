"""Safety checks of predicted motions and the braking law (pure functions).

A prediction is *safe* when the footprint keeps at least the required clearance from the static
obstacles and from the predicted moving discs at every step of the first ``safety_steps``
steps. The static clearance is the exact distance from the footprint rectangle to the obstacle
cells (``safety.footprint_model=rectangle``, :mod:`jaxwheel.control.exact_clearance`; with
``circles`` the cost's covering circles on the SDF). The required clearance shrinks with the predicted speed
(:func:`jaxwheel.control.clearance.speed_margin` between ``safety.min_margin`` at creep speed and
``safety.margin`` at full speed; the speed of step k is the footprint's, measured from the
predicted poses k - 1 and k). When the robot already starts closer than that (squeezing through
a door), a motion is accepted if it never gets closer than the current clearance minus ``slack``
and never touches (clearance >= 0): otherwise no motion at all would be allowed next to a wall.
"""

from __future__ import annotations

import math
from dataclasses import replace

import jax
import jax.numpy as jnp
import numpy as np

from jaxwheel.control.cost import (
    CostSettings,
    MovingObstacles,
    ObstacleField,
    footprint_clearance,
    moving_clearance,
    step_margins,
)
from jaxwheel.control.exact_clearance import rectangle_clearance, window_reach


def static_clearance(field: ObstacleField, states: jax.Array, settings: CostSettings):
    """Clearance (m) of the footprint to the static obstacles at poses (..., 3) -> (...): exact
    for ``safety_model`` rectangle (within the window's reach), else the cost's measure.

    The exact search runs only when some pose may be within its reach of an obstacle cell: the
    covering circles contain the rectangle, and the bilinear field reads at most one cell above
    the true distance (measured <= 2.5 cm at 5 cm cells), so circles clearing the reach by a
    cell everywhere put every cell beyond it, where the search would return
    ``max(sampled, reach)`` anyway (in open space the check then costs the circles' lookups)."""
    sampled = jnp.min(footprint_clearance(field, states, settings), axis=-1)
    if settings.safety_model != "rectangle" or settings.exact_window_cells <= 0:
        return sampled
    x_min, x_max, half_width = settings.rectangle
    reach = window_reach(settings.exact_window_cells, field.resolution,
                         math.hypot(0.5 * (x_max - x_min), half_width))
    circles = sampled if settings.footprint_model == "circles" else jnp.min(
        footprint_clearance(field, states, replace(settings, footprint_model="circles")), axis=-1)
    far = jnp.min(circles) >= reach + field.resolution

    def exact(values):
        return rectangle_clearance(field, states, settings.rectangle,
                                   settings.exact_window_cells, values)

    return jax.lax.cond(far, lambda values: jnp.maximum(values, reach).astype(values.dtype),
                        exact, sampled)


def pose_clearance(
    field: ObstacleField, moving: MovingObstacles, states: jax.Array, settings: CostSettings
) -> jax.Array:
    """Smallest clearance (m) of the footprint at poses (..., T, 3) -> (..., T): static
    obstacles (:func:`static_clearance`) and moving discs (covering circles)."""
    static = static_clearance(field, states, settings)
    big = jnp.asarray(jnp.inf, static.dtype)
    mov = moving_clearance(states, moving._replace(centres=moving.centres[:, : states.shape[-2]]),
                           settings)
    mov = jnp.where(moving.mask > 0, mov, big)
    return jnp.minimum(static, jnp.min(mov, axis=(-2, -1)))


def required_clearance(clearance_now: jax.Array, margin, slack: float) -> jax.Array:
    """Clearance a prediction must keep: the margin, or (if already closer) no worse than now."""
    return jnp.maximum(jnp.minimum(margin, clearance_now - slack), 0.0)


def predicted_speeds(states: jax.Array, settings: CostSettings) -> jax.Array:
    """Footprint speed (m/s) of each step of poses (..., T, 3) -> (..., T - 1): chord length
    and heading change over dt (headings unwrapped, as the rollouts give them)."""
    step = jnp.diff(states, axis=-2) / settings.dt
    v = jnp.sqrt(jnp.maximum(step[..., 0] ** 2 + step[..., 1] ** 2, 1e-12))  # (finite grad)
    return v, step[..., 2]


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
    clearance now). ``margin`` is the full-speed margin (possibly capped near the goal); the
    margin of each step follows the speed curve of ``settings`` (off: ``margin`` throughout)."""
    window = states[..., : steps + 1, :]
    clear = pose_clearance(field, moving, window, settings)
    now = clear[..., 0]
    v, w = predicted_speeds(window, settings)
    margins = step_margins(v, w, margin, settings.safety_min_margin, settings)
    required = required_clearance(now[..., None], margins, slack)
    future = clear[..., 1:]
    safe = jnp.all(jnp.isfinite(future) & (future >= required), axis=-1)
    return safe, jnp.min(future, axis=-1), now


def brake_command(velocity, a_max: float, alpha_max: float, period: float) -> np.ndarray:
    """The next command towards standing still under the acceleration limits (numpy)."""
    v, w = float(velocity[0]), float(velocity[1])
    dv, dw = a_max * period, alpha_max * period
    return np.array(
        [np.sign(v) * max(abs(v) - dv, 0.0), np.sign(w) * max(abs(w) - dw, 0.0)], dtype=float
    )
