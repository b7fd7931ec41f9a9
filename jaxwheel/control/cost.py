"""The MPC cost (paper eq. 4-5 plus the terms a real chair needs), as one pure function.

:func:`mpc_cost` ``(controls (N, 2), problem, weights, settings) -> (total, breakdown)`` is the
single implementation of the cost: the gradient solver (:mod:`jaxwheel.control.mpc`) evaluates
it batched (leading axes of ``controls`` broadcast, :func:`cost_terms`), the Ipopt cross-check
reuses the same definitions. Every term is a sum over the predicted steps k = 1..N (the current
state k = 0 does not depend on the controls) multiplied by its weight:

===================  ======================================================================
term                 definition (summed over k = 1..N unless stated)
===================  ======================================================================
tracking  (lambda)   (x_k - x_ref,k)^2 + (y_k - y_ref,k)^2                   paper J1 + J2
effort_v  (beta)     v_k^2 over k = 0..N-1                                    paper J3
via       (gamma)    (x_s - x_via)^2 + (y_s - y_via)^2 at each via step s     paper J4 + J5
via_heading          2 (1 - cos(theta_s - theta_via)) at each via step
heading              2 (1 - cos(theta_k - theta_ref,k))  (~ squared heading error)
effort_w  (omega)    w_k^2
rate_v, rate_w       (u_k - u_{k-1})^2 over k = 0..N-1, u_{-1} = the previous command
terminal             (x_N - x_ref,N)^2 + (y_N - y_ref,N)^2
terminal_heading     2 (1 - cos(theta_N - theta_ref,N))
obstacle             sum over footprint circles of relu(margin - (sdf(c) - r))^2
state_bounds         relu(lo + m - p)^2 + relu(p - hi + m)^2 for p = x_k, y_k   (eq. 5)
moving_obstacle      sum over circles and discs of mask * relu(margin - clearance)^2
===================  ======================================================================

The squared hinges are C1, so gradients are continuous. The obstacle field is the signed
distance field packed for speed (:func:`pack_sdf`): each cell stores its four bilinear corner
values, so one lookup is one 4-wide gather; it equals :func:`jaxwheel.maps.sdf.sdf_query`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxwheel.maps.sdf import SignedDistanceField

TERM_NAMES = (
    "tracking",
    "effort_v",
    "via",
    "via_heading",
    "heading",
    "effort_w",
    "rate_v",
    "rate_w",
    "terminal",
    "terminal_heading",
    "obstacle",
    "state_bounds",
    "moving_obstacle",
)


class CostWeights(NamedTuple):
    """Weights as a pytree of scalars (so ``jax.grad`` w.r.t. them works); see CostWeightsConfig."""

    lambda_: jax.Array
    beta: jax.Array
    gamma: jax.Array
    via_heading: jax.Array
    heading: jax.Array
    omega: jax.Array
    rate_v: jax.Array
    rate_w: jax.Array
    terminal: jax.Array
    terminal_heading: jax.Array
    obstacle: jax.Array
    state_bounds: jax.Array
    moving_obstacle: jax.Array

    @classmethod
    def from_config(cls, cfg, dtype=jnp.float32) -> CostWeights:
        """From a :class:`~jaxwheel.control.config.CostWeightsConfig` (or any object/dict)."""
        get = cfg.get if isinstance(cfg, dict) else lambda k: getattr(cfg, k)
        return cls(*(jnp.asarray(float(get(k)), dtype) for k in cls._fields))


# Which weight multiplies which term.
TERM_WEIGHT = dict(zip(TERM_NAMES, CostWeights._fields, strict=True))


class ObstacleField(NamedTuple):
    """A signed distance field packed for fast lookups: ``corners`` (H, W, 4) =
    (v[r, c], v[r, c+1], v[r+1, c], v[r+1, c+1]) clamped at the border."""

    corners: jax.Array
    origin: jax.Array
    resolution: jax.Array


class MovingObstacles(NamedTuple):
    """Predicted discs: ``centres`` (K, N+1, 2), ``radii`` (K,), ``mask`` (K,) (1 = present)."""

    centres: jax.Array
    radii: jax.Array
    mask: jax.Array


class MPCProblem(NamedTuple):
    """Everything one MPC solve depends on (a pytree of arrays; sizes are static)."""

    x0: jax.Array  # (3,) current pose
    u_prev: jax.Array  # (2,) previous command (inside the input bounds)
    reference: jax.Array  # (N+1, 3) reference poses
    via_poses: jax.Array  # (V, 3)
    via_mask: jax.Array  # (V,) 1 = via point used
    field: ObstacleField
    state_lo: jax.Array  # (2,) x_min, y_min of the local window (eq. 5)
    state_hi: jax.Array  # (2,) x_max, y_max
    moving: MovingObstacles
    weights: CostWeights


@dataclass(frozen=True)
class CostSettings:
    """Static (hashable) parameters of the cost: discretisation, geometry, margins."""

    dt: float
    via_steps: tuple[int, ...]  # horizon step of each via point, in [1, N]
    circle_offsets: tuple[tuple[float, float], ...]  # footprint circle centres in base_link
    circle_radius: float
    obstacle_margin: float = 0.15
    moving_margin: float = 0.3
    bounds_margin: float = 0.3


@jax.jit
def pack_sdf(sdf: SignedDistanceField) -> ObstacleField:
    """Pack a :class:`SignedDistanceField` into an :class:`ObstacleField` (once per map update)."""
    v = sdf.values
    down = jnp.concatenate([v[1:], v[-1:]], axis=0)  # v[min(r+1, H-1), c]
    right = jnp.concatenate([v[:, 1:], v[:, -1:]], axis=1)
    down_right = jnp.concatenate([down[:, 1:], down[:, -1:]], axis=1)
    corners = jnp.stack([v, right, down, down_right], axis=-1)
    return ObstacleField(corners=corners, origin=sdf.origin, resolution=sdf.resolution)


def field_distance(field: ObstacleField, points: jax.Array) -> jax.Array:
    """Signed distance (m) at world points (..., 2): bilinear, same values as ``sdf_query``."""
    dtype = field.corners.dtype
    ox, oy, yaw = field.origin[0], field.origin[1], field.origin[2]
    dx, dy = points[..., 0] - ox, points[..., 1] - oy
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    gx, gy = c * dx + s * dy, -s * dx + c * dy
    h, w = field.corners.shape[:2]
    fc = jnp.clip(gx / field.resolution - 0.5, 0.0, w - 1.0)
    fr = jnp.clip(gy / field.resolution - 0.5, 0.0, h - 1.0)
    r0 = jnp.clip(jnp.floor(fr), 0, max(h - 2, 0))
    c0 = jnp.clip(jnp.floor(fc), 0, max(w - 2, 0))
    tr = (fr - r0).astype(dtype)
    tc = (fc - c0).astype(dtype)
    index = r0.astype(jnp.int32) * w + c0.astype(jnp.int32)
    v = jnp.take(field.corners.reshape(h * w, 4), index, axis=0, mode="clip")
    top = v[..., 0] + tc * (v[..., 1] - v[..., 0])
    bottom = v[..., 2] + tc * (v[..., 3] - v[..., 2])
    return top + tr * (bottom - top)


def cumsum(x: jax.Array, axis: int) -> jax.Array:
    """Cumulative sum by a log-depth associative scan (XLA:CPU's cumsum is several times slower)."""
    return jax.lax.associative_scan(jnp.add, x, axis=axis % x.ndim)


_SINC_SERIES_BELOW = 1e-3  # |a| below which sin(a)/a = 1 - a^2/6 (error < a^4/120 < 1e-14)


def _predict(x0: jax.Array, controls: jax.Array, dt: float):
    """Poses (..., N+1, 3) and the cos/sin of their headings (..., N+1) under controls."""
    v, w = controls[..., 0], controls[..., 1]
    turned = dt * cumsum(w, axis=-1)  # (..., N) heading change after each step
    heading = x0[2] + jnp.concatenate([jnp.zeros_like(turned[..., :1]), turned], axis=-1)
    c, s = jnp.cos(heading), jnp.sin(heading)  # (..., N+1)
    # Exact arc of unicycle_step: the chord is v dt sinc(a/2) long along the mid heading
    # theta_k + a/2 (a = w dt); cos/sin of the mid heading by the angle-addition formulas.
    half = 0.5 * dt * w
    small = jnp.abs(half) < _SINC_SERIES_BELOW
    safe = jnp.where(small, 1.0, half)  # double-where: finite gradient at w = 0
    sh, ch = jnp.sin(half), jnp.cos(half)
    sinc = jnp.where(small, 1.0 - half * half / 6.0, sh / safe)
    chord = v * dt * sinc
    ck, sk = c[..., :-1], s[..., :-1]
    step = jnp.stack([chord * (ck * ch - sk * sh), chord * (sk * ch + ck * sh)], axis=-1)
    xy = x0[:2] + cumsum(step, axis=-2)
    first = jnp.broadcast_to(x0[:2], (*xy.shape[:-2], 1, 2)).astype(xy.dtype)
    states = jnp.concatenate([jnp.concatenate([first, xy], axis=-2), heading[..., None]], -1)
    return states, c, s


def predict_states(x0: jax.Array, controls: jax.Array, dt: float) -> jax.Array:
    """Poses (..., N+1, 3) under controls (..., N, 2) from x0 (3,), without a sequential scan.

    The exact constant-(v, w) arcs of :func:`jaxwheel.robot.kinematics.unicycle_step` (tested
    equal to ``robot.rollout``); headings are cumulative sums (not wrapped), positions too.
    """
    return _predict(x0, controls, dt)[0]


def _centres(states, c, s, settings: CostSettings):
    offsets = np.asarray(settings.circle_offsets, dtype=float)
    ox = jnp.asarray(offsets[:, 0], states.dtype)
    oy = jnp.asarray(offsets[:, 1], states.dtype)
    c, s = c[..., None], s[..., None]
    return jnp.stack(
        [states[..., 0:1] + c * ox - s * oy, states[..., 1:2] + s * ox + c * oy], axis=-1
    )


def circle_centres(states: jax.Array, settings: CostSettings) -> jax.Array:
    """World centres (..., K, 2) of the footprint circles at poses (..., 3)."""
    return _centres(states, jnp.cos(states[..., 2]), jnp.sin(states[..., 2]), settings)


def footprint_clearance(field: ObstacleField, states: jax.Array, settings: CostSettings):
    """Clearance (m) of each footprint circle, sdf(centre) - radius: (..., K)."""
    return field_distance(field, circle_centres(states, settings)) - settings.circle_radius


def moving_clearance(states: jax.Array, moving: MovingObstacles, settings: CostSettings):
    """Clearance (m) of each circle to each moving disc at each step: (..., N+1, K_circ, K_mov)."""
    centres = circle_centres(states, settings)  # (..., N+1, Kc, 2)
    obstacles = jnp.swapaxes(moving.centres, 0, 1)  # (N+1, Km, 2)
    diff = centres[..., :, :, None, :] - obstacles[:, None, :, :]
    dist = jnp.sqrt(jnp.sum(diff * diff, axis=-1) + 1e-12)
    return dist - settings.circle_radius - moving.radii


def _hinge2(x):
    return jnp.square(jnp.maximum(x, 0.0))


def cost_terms(
    controls: jax.Array, problem: MPCProblem, weights: CostWeights, settings: CostSettings
) -> dict[str, jax.Array]:
    """Weighted cost terms, each of shape ``controls.shape[:-2]`` (leading axes broadcast)."""
    states, cos_h, sin_h = _predict(problem.x0, controls, settings.dt)
    pred = states[..., 1:, :]
    ref = problem.reference[1:]
    v, w = controls[..., 0], controls[..., 1]
    pos_err = jnp.sum(jnp.square(pred[..., :2] - ref[:, :2]), axis=-1)
    prev = jnp.broadcast_to(problem.u_prev, (*controls.shape[:-2], 1, 2))
    rate = jnp.diff(jnp.concatenate([prev, controls], axis=-2), axis=-2)
    # 2 (1 - cos(theta - theta_ref)) from the cosines/sines already computed.
    head_err = 2.0 * (1.0 - (cos_h[..., 1:] * jnp.cos(ref[:, 2]) + sin_h[..., 1:] * jnp.sin(ref[:, 2])))

    steps = np.asarray(settings.via_steps, dtype=int)
    at_via = states[..., steps, :]  # (..., V, 3)
    via_pos = jnp.sum(jnp.square(at_via[..., :2] - problem.via_poses[:, :2]), -1)
    via_head = 2.0 * (1.0 - (cos_h[..., steps] * jnp.cos(problem.via_poses[:, 2])
                             + sin_h[..., steps] * jnp.sin(problem.via_poses[:, 2])))

    centres = _centres(pred, cos_h[..., 1:], sin_h[..., 1:], settings)
    clearance = field_distance(problem.field, centres) - settings.circle_radius
    margin_lo = problem.state_lo + settings.bounds_margin
    margin_hi = problem.state_hi - settings.bounds_margin
    bounds = _hinge2(margin_lo - pred[..., :2]) + _hinge2(pred[..., :2] - margin_hi)

    def moving_cost(states):
        clear = moving_clearance(states[..., 1:, :], problem.moving._replace(
            centres=problem.moving.centres[:, 1:]), settings)
        pen = problem.moving.mask * _hinge2(settings.moving_margin - clear)
        return jnp.sum(pen, axis=(-3, -2, -1))

    batch = controls.shape[:-2]
    moving = jax.lax.cond(
        jnp.any(problem.moving.mask > 0),
        moving_cost,
        lambda s: jnp.zeros(batch, s.dtype),
        states,
    )
    raw = {
        "tracking": jnp.sum(pos_err, -1),
        "effort_v": jnp.sum(v * v, -1),
        "via": jnp.sum(problem.via_mask * via_pos, -1),
        "via_heading": jnp.sum(problem.via_mask * via_head, -1),
        "heading": jnp.sum(head_err, -1),
        "effort_w": jnp.sum(w * w, -1),
        "rate_v": jnp.sum(jnp.square(rate[..., 0]), -1),
        "rate_w": jnp.sum(jnp.square(rate[..., 1]), -1),
        "terminal": pos_err[..., -1],
        "terminal_heading": head_err[..., -1],
        "obstacle": jnp.sum(_hinge2(settings.obstacle_margin - clearance), (-2, -1)),
        "state_bounds": jnp.sum(bounds, (-2, -1)),
        "moving_obstacle": moving,
    }
    return {k: getattr(weights, TERM_WEIGHT[k]) * raw[k] for k in TERM_NAMES}


def total_cost(controls, problem: MPCProblem, weights: CostWeights, settings: CostSettings):
    """Sum of :func:`cost_terms` (shape ``controls.shape[:-2]``)."""
    terms = cost_terms(controls, problem, weights, settings)
    return sum(terms.values())


def mpc_cost(controls, problem: MPCProblem, weights: CostWeights, settings: CostSettings):
    """The MPC cost of one control sequence (N, 2): ``(total, {term: weighted value})``."""
    terms = cost_terms(controls, problem, weights, settings)
    return sum(terms.values()), terms
