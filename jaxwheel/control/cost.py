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
distance field (:func:`pack_sdf`) read by :func:`field_distance`, which equals
:func:`jaxwheel.maps.sdf.sdf_query` (bilinear) but is faster on XLA:CPU.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxwheel.control.clearance import check_margins, footprint_speed, speed_margin
from jaxwheel.control.fastmath import sin_cos
from jaxwheel.control.via_points import via_steps
from jaxwheel.maps.sdf import SignedDistanceField, to_device
from jaxwheel.robot.footprint import (
    circumscribed_radius,
    footprint_boundary,
    footprint_circles,
    footprint_rectangle,
    inscribed_radius,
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


class ObstacleField(NamedTuple):
    """The signed distance field as the cost reads it: ``values`` (H, W) metres at cell centres,
    ``origin`` (3,), ``resolution`` () (see :func:`pack_sdf`)."""

    values: jax.Array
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
    # (2,) obstacle and safety margins of this solve (m), e.g. capped near a tight goal
    # (:func:`jaxwheel.control.mpc.goal_margins`); None = the static settings' margins.
    margins: jax.Array | None = None


@dataclass(frozen=True)
class CostSettings:
    """Static (hashable) parameters of the cost and of the safety check's geometry:
    discretisation, footprint, margins and their speed curve (:mod:`jaxwheel.control.clearance`).

    ``footprint_model`` (the cost's) ``rectangle``: the clearance is the signed distance field
    at ``boundary_points`` on the footprint rectangle's boundary (corners included);
    ``circles``: the covering circles. ``safety_model`` ``rectangle``: the safety check
    measures the exact rectangle-to-cells distance (:mod:`jaxwheel.control.exact_clearance`);
    ``circles``: the cost's circles. The defaults of the fields below ``w_abs_max`` are the
    circle model with fixed margins (the settings before the rectangle, what a hand-built
    CostSettings gets); :meth:`from_config` fills them from the config."""

    dt: float
    via_steps: tuple[int, ...]  # horizon step of each via point, in [1, N]
    circle_offsets: tuple[tuple[float, float], ...]  # footprint circle centres in base_link
    circle_radius: float
    obstacle_margin: float  # cost.obstacle_margin (jaxwheel.control.config.CostConfig)
    moving_margin: float  # cost.moving_obstacle_margin
    bounds_margin: float  # cost.state_bounds_margin
    w_abs_max: float = float("inf")  # bound on |w| of the controls (lets rollouts skip trig)
    footprint_model: str = "circles"  # cost.footprint_model: rectangle | circles
    boundary_points: tuple[tuple[float, float], ...] = ()  # rectangle: boundary in base_link
    rectangle: tuple[float, float, float] = (0.0, 0.0, 0.0)  # x_min, x_max, half_width
    safety_model: str = "circles"  # safety.footprint_model: rectangle | circles
    exact_window_cells: int = 0  # safety.exact_window_cells (rectangle model)
    # the speed curve (None: fixed margins): cost.min_obstacle_margin, safety.min_margin,
    # safety.creep_speed, safety.full_speed; speed_radius = the circumscribed radius
    min_obstacle_margin: float | None = None
    safety_min_margin: float | None = None
    creep_speed: float = 0.0
    full_speed: float = 1.0
    speed_radius: float = 0.0

    @classmethod
    def from_config(cls, cfg, robot) -> CostSettings:
        """From a :class:`~jaxwheel.control.config.ControllerConfig` and the robot's footprint
        and turn-rate bounds (ConfigError when a margin leaves no passage: :func:`check_margins`)."""
        check_margins(cfg.cost, cfg.safety, inscribed_radius(robot))
        centres, radius = footprint_circles(robot)
        boundary = footprint_boundary(robot, cfg.cost.footprint_points)
        return cls(
            dt=float(cfg.dt),
            via_steps=via_steps(cfg.via.taus, cfg.horizon),
            circle_offsets=tuple((float(x), float(y)) for x, y in np.asarray(centres)),
            circle_radius=float(radius),
            obstacle_margin=float(cfg.cost.obstacle_margin),
            moving_margin=float(cfg.cost.moving_obstacle_margin),
            bounds_margin=float(cfg.cost.state_bounds_margin),
            w_abs_max=float(max(abs(robot.w_min), abs(robot.w_max))),
            footprint_model=str(cfg.cost.footprint_model),
            boundary_points=tuple((float(x), float(y)) for x, y in boundary),
            rectangle=tuple(float(b) for b in footprint_rectangle(robot)),
            safety_model=str(cfg.safety.footprint_model),
            exact_window_cells=int(cfg.safety.exact_window_cells),
            min_obstacle_margin=float(cfg.cost.min_obstacle_margin),
            safety_min_margin=float(cfg.safety.min_margin),
            creep_speed=float(cfg.safety.creep_speed),
            full_speed=float(cfg.safety.full_speed),
            speed_radius=float(circumscribed_radius(robot)),
        )

    @property
    def part_offsets(self) -> tuple[tuple[float, float], ...]:
        """Where the obstacle term reads the field (base_link): circle centres or boundary."""
        return self.boundary_points if self.footprint_model == "rectangle" else self.circle_offsets

    @property
    def part_radius(self) -> float:
        """Subtracted from the field at :attr:`part_offsets`: the circles' radius, or 0."""
        return 0.0 if self.footprint_model == "rectangle" else self.circle_radius


def step_margins(v, w, margin, minimum, settings: CostSettings):
    """The margin (m) at each predicted step of speeds v, w (..., N): ``margin`` when the curve
    is off (``minimum`` None), else :func:`jaxwheel.control.clearance.speed_margin` at the
    footprint's speed (|v| + R |w|) between ``minimum`` and ``margin``."""
    if minimum is None:
        return margin
    speed = footprint_speed(v, w, settings.speed_radius)
    return speed_margin(speed, margin, minimum, settings.creep_speed, settings.full_speed)


def pack_sdf(sdf: SignedDistanceField, dtype=jnp.float32) -> ObstacleField:
    """The :class:`ObstacleField` of a :class:`SignedDistanceField` (once per map update)."""
    return ObstacleField(
        values=to_device(sdf.values, dtype),
        origin=to_device(sdf.origin, dtype),
        resolution=to_device(sdf.resolution, dtype),
    )


def field_distance(field: ObstacleField, points: jax.Array) -> jax.Array:
    """Signed distance (m) at world points (..., 2): bilinear, same values as ``sdf_query``."""
    return field_distance_xy(field, points[..., 0], points[..., 1])


def field_distance_xy(field: ObstacleField, px: jax.Array, py: jax.Array) -> jax.Array:
    """:func:`field_distance` at points given as separate x and y arrays."""
    # (Not grid_affine's folded map: the same transform, but this rounding is what the solver's
    # small batches have always used, so their solves stay bit for bit.)
    ox, oy, yaw = field.origin[0], field.origin[1], field.origin[2]
    dx, dy = px - ox, py - oy
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    gx, gy = c * dx + s * dy, -s * dx + c * dy
    return field_distance_grid(field, gx / field.resolution - 0.5, gy / field.resolution - 0.5)


def grid_affine(field: ObstacleField):
    """``(a, b, kc, kr)``: a world point's continuous cell index (centres at integers) is
    column ``a x + b y + kc``, row ``a y - b x + kr`` (the grid's rotation and scale folded into
    one affine map: two multiply-adds per coordinate and no division per point)."""
    ox, oy, yaw = field.origin[0], field.origin[1], field.origin[2]
    inv = 1.0 / field.resolution
    a, b = jnp.cos(yaw) * inv, jnp.sin(yaw) * inv
    return a, b, -(a * ox + b * oy) - 0.5, b * ox - a * oy - 0.5


def field_distance_grid(field: ObstacleField, fc: jax.Array, fr: jax.Array) -> jax.Array:
    """Bilinear signed distance at continuous cell indices (column ``fc``, row ``fr``), clamped
    to the grid like ``sdf_query``.

    Four scalar gathers from the flattened grid (on XLA:CPU several times faster than one
    4-wide gather from a packed corner array).
    """
    dtype = field.values.dtype
    h, w = field.values.shape
    fc = jnp.clip(fc, 0.0, w - 1.0)
    fr = jnp.clip(fr, 0.0, h - 1.0)
    r0 = jnp.clip(jnp.floor(fr), 0, max(h - 2, 0))
    c0 = jnp.clip(jnp.floor(fc), 0, max(w - 2, 0))
    tr = (fr - r0).astype(dtype)
    tc = (fc - c0).astype(dtype)
    index = r0.astype(jnp.int32) * w + c0.astype(jnp.int32)
    flat = field.values.reshape(h * w)
    right = 1 if w > 1 else 0  # sdf_query clamps c0 + 1 and r0 + 1 to the grid
    down = w if h > 1 else 0
    v00 = jnp.take(flat, index, mode="clip")
    v01 = jnp.take(flat, index + right, mode="clip")
    v10 = jnp.take(flat, index + down, mode="clip")
    v11 = jnp.take(flat, index + down + right, mode="clip")
    top = v00 + tc * (v01 - v00)
    bottom = v10 + tc * (v11 - v10)
    return top + tr * (bottom - top)


def _circle_grid(field: ObstacleField, r, settings: CostSettings):
    """Continuous cell indices (column, row) of each footprint circle's centre along a rollout:
    a list of K pairs shaped like ``r.x``. The pose goes into grid coordinates once and each
    circle adds its offset rotated by the heading (two multiply-adds per coordinate)."""
    a, b, kc, kr = grid_affine(field)
    gc, gr = a * r.x + b * r.y + kc, a * r.y - b * r.x + kr
    hc, hs = a * r.cos + b * r.sin, a * r.sin - b * r.cos  # heading in grid axes, per metre
    out = []
    for ox, oy in settings.part_offsets:
        fc, fr = gc + ox * hc, gr + ox * hs
        if oy:
            fc, fr = fc - oy * hs, fr + oy * hc
        out.append((fc, fr))
    return out


def _points_distance(field: ObstacleField, r, offsets) -> jax.Array:
    """The field (m) at body-frame points ``offsets`` (P static) along a rollout: (..., P, N).

    The points on an axis of their own (not a Python loop as for the few circles: one lookup
    whose size grows with P, so the program and its compile time do not)."""
    a, b, kc, kr = grid_affine(field)
    gc, gr = a * r.x + b * r.y + kc, a * r.y - b * r.x + kr
    hc, hs = a * r.cos + b * r.sin, a * r.sin - b * r.cos  # heading in grid axes, per metre
    pts = np.asarray(offsets, dtype=np.float64)
    ox = jnp.asarray(pts[:, 0:1], r.x.dtype)  # (P, 1)
    oy = jnp.asarray(pts[:, 1:2], r.x.dtype)
    e = lambda x: x[..., None, :]  # noqa: E731  (..., 1, N)
    fc = e(gc) + ox * e(hc) - oy * e(hs)
    fr = e(gr) + ox * e(hs) + oy * e(hc)
    return field_distance_grid(field, fc, fr)


def cumsum(x: jax.Array) -> jax.Array:
    """Cumulative sum over the last axis as a product with a triangular matrix of ones.

    The horizon is short (N <= ~100), and on XLA:CPU the matrix product is several times faster
    than ``jnp.cumsum`` or an associative scan along the minor axis (measured).
    """
    n = x.shape[-1]
    return x @ jnp.triu(jnp.ones((n, n), x.dtype))


def _sum_last(x: jax.Array) -> jax.Array:
    """Sum over the last axis as a matrix-vector product (faster than a row reduction on CPU)."""
    return x @ jnp.ones((x.shape[-1],), x.dtype)


_SINC_SERIES_BELOW = 1e-3  # |a| below which sin(a)/a = 1 - a^2/6 (error < a^4/120 < 1e-14)


class Rollout(NamedTuple):
    """Predicted poses k = 1..N as separate arrays (..., N) (structure of arrays)."""

    x: jax.Array
    y: jax.Array
    heading: jax.Array  # not wrapped
    cos: jax.Array
    sin: jax.Array


# Below this bound on |w dt / 2| the half-turn's sin/cos are Taylor polynomials (the first
# dropped terms, x^9/9! and x^10/10!, are < 3e-15 at 0.1 rad: exact in float32 and float64).
_POLY_HALF_TURN_BELOW = 0.1


def _sin_cos_small(x):
    x2 = x * x
    sin = x * (1.0 - x2 / 6.0 * (1.0 - x2 / 20.0 * (1.0 - x2 / 42.0 * (1.0 - x2 / 72.0))))
    cos = 1.0 - x2 / 2.0 * (1.0 - x2 / 12.0 * (1.0 - x2 / 30.0 * (1.0 - x2 / 56.0)))
    return sin, cos


def rollout_soa(
    x0: jax.Array, v: jax.Array, w: jax.Array, dt: float, w_abs_max: float = float("inf")
) -> Rollout:
    """Poses after each of N steps under speeds v, w (..., N) from x0 (3,), without a scan.

    The exact constant-(v, w) arc of :func:`jaxwheel.robot.kinematics.unicycle_step`: the chord
    of step k is v dt sinc(a/2) long along the mid heading theta_k + a/2 (a = w dt), its cos/sin
    from the angle-addition formulas; headings and positions are cumulative sums. ``w_abs_max``
    (static) bounds |w|: when |w| dt / 2 <= 0.1 rad the half-turn's sin/cos are polynomials.
    """
    heading = x0[2] + dt * cumsum(w)  # (..., N) after each step
    s, c = sin_cos(heading)  # vectorised polynomials in float32 (jaxwheel.control.fastmath)
    c0 = jnp.broadcast_to(jnp.cos(x0[2]), c[..., :1].shape).astype(c.dtype)
    s0 = jnp.broadcast_to(jnp.sin(x0[2]), s[..., :1].shape).astype(s.dtype)
    ck = jnp.concatenate([c0, c[..., :-1]], axis=-1)  # at the start of each step
    sk = jnp.concatenate([s0, s[..., :-1]], axis=-1)
    half = 0.5 * dt * w
    small = jnp.abs(half) < _SINC_SERIES_BELOW
    safe = jnp.where(small, 1.0, half)  # double-where: finite gradient at w = 0
    if 0.5 * dt * w_abs_max <= _POLY_HALF_TURN_BELOW:
        sh, ch = _sin_cos_small(half)
    else:
        sh, ch = jnp.sin(half), jnp.cos(half)
    chord = v * dt * jnp.where(small, 1.0 - half * half / 6.0, sh / safe)
    x = x0[0] + cumsum(chord * (ck * ch - sk * sh))
    y = x0[1] + cumsum(chord * (sk * ch + ck * sh))
    return Rollout(x=x, y=y, heading=heading, cos=c, sin=s)


def predict_states(x0: jax.Array, controls: jax.Array, dt: float) -> jax.Array:
    """Poses (..., N+1, 3) under controls (..., N, 2) from x0 (3,) (headings not wrapped).

    Equals ``jaxwheel.robot.rollout`` (tested); see :func:`rollout_soa`.
    """
    r = rollout_soa(x0, controls[..., 0], controls[..., 1], dt)
    states = jnp.stack([r.x, r.y, r.heading], axis=-1)
    first = jnp.broadcast_to(x0, (*states.shape[:-2], 1, 3)).astype(states.dtype)
    return jnp.concatenate([first, states], axis=-2)


def _circle_xy(x, y, c, s, settings: CostSettings):
    """World (x, y) of each footprint circle: a list of K pairs of arrays shaped like x.

    A Python loop over the few circles: measured ~3x faster on XLA:CPU than one array with the
    circles on a leading axis.
    """
    return _points_xy(x, y, c, s, settings.circle_offsets)


def _points_xy(x, y, c, s, offsets):
    """World (x, y) of body-frame points ``offsets`` at poses given as arrays: K pairs."""
    return [(x + c * ox - s * oy, y + s * ox + c * oy) for ox, oy in offsets]


def circle_centres(states: jax.Array, settings: CostSettings) -> jax.Array:
    """World centres (..., K, 2) of the footprint circles at poses (..., 3)."""
    c, s = jnp.cos(states[..., 2]), jnp.sin(states[..., 2])
    xy = _circle_xy(states[..., 0], states[..., 1], c, s, settings)
    return jnp.stack([jnp.stack(p, axis=-1) for p in xy], axis=-2)


def footprint_clearance(field: ObstacleField, states: jax.Array, settings: CostSettings):
    """Clearance (m) of each footprint part at poses (..., 3) read from the SDF: (..., K).

    ``circles``: sdf(centre) - radius of each covering circle (2.6 cm short of the rectangle's
    clearance along the WHILL's sides). ``rectangle``: the SDF at each boundary point; their
    minimum is the rectangle's clearance up to the field's own error and the sampling's. The
    field's values are distances between cell centres minus half a cell, read bilinearly:
    exact along a cell face (a wall), but up to ~2.5 cm above the exact distance near a
    cell's convex corner at 5 cm cells (measured on random maps: 1.8 cm at 1 cm spacing,
    2.5 cm at 7.9 cm, tests/control/test_footprint_clearance.py) and up to ~2 cm below it in a concave corner (the interpolated minimum of two walls);
    between two points spaced s apart a point obstacle at distance d is seen at
    sqrt(d^2 + s^2 / 4), s^2 / (8 d) too far (0.6 cm at s = 8 cm, d = 0.12 m). That is why the
    cost margin keeps a cushion above the safety margin, and the safety check measures the
    exact distance instead (:func:`jaxwheel.control.safety.pose_clearance`)."""
    c, s = jnp.cos(states[..., 2]), jnp.sin(states[..., 2])
    xy = _points_xy(states[..., 0], states[..., 1], c, s, settings.part_offsets)
    points = jnp.stack([jnp.stack(p, axis=-1) for p in xy], axis=-2)
    return field_distance(field, points) - settings.part_radius


def moving_clearance(states: jax.Array, moving: MovingObstacles, settings: CostSettings):
    """Clearance (m) of each circle to each moving disc at each step: (..., N+1, K_circ, K_mov)."""
    centres = circle_centres(states, settings)  # (..., N+1, Kc, 2)
    obstacles = jnp.swapaxes(moving.centres, 0, 1)  # (N+1, Km, 2)
    diff = centres[..., :, :, None, :] - obstacles[:, None, :, :]
    dist = jnp.sqrt(jnp.sum(diff * diff, axis=-1) + 1e-12)
    return dist - settings.circle_radius - moving.radii


def _hinge2(x):
    return jnp.square(jnp.maximum(x, 0.0))


def _moving_penalty(circles, moving: MovingObstacles, settings: CostSettings):
    """Unweighted moving-disc cost (...) of the footprint circles' world positions (k = 1..N),
    vectorised over the discs: the form to differentiate (its gradient is 1.3-2x faster than
    :func:`_moving_penalty_per_disc`'s, measured at 4 to 261 sequences)."""
    centres = moving.centres[:, 1:]  # (Km, N, 2)
    total = 0.0
    for cx, cy in circles:
        dx = cx[..., None, :] - centres[:, :, 0]  # (..., Km, N)
        dy = cy[..., None, :] - centres[:, :, 1]
        clear = jnp.sqrt(dx * dx + dy * dy + 1e-12) - settings.circle_radius
        clear = clear - moving.radii[:, None]
        pen = moving.mask[:, None] * _hinge2(settings.moving_margin - clear)
        total = total + jnp.sum(pen, axis=-2)
    return _sum_last(total)


def _moving_penalty_per_disc(circles, moving: MovingObstacles, settings: CostSettings):
    """:func:`_moving_penalty` as a sum over circles and discs of arrays shaped like the
    rollout: the form to evaluate (no (..., discs, N) intermediates and no reduction over the
    disc axis; 2000 x 56 rollouts with people 11.8 -> 2.5 ms, the 261 candidates 1.06 ->
    0.36 ms, measured; masked discs are computed too, the padding is static)."""
    centres = moving.centres[:, 1:]  # (Km, N, 2)
    total = 0.0
    for cx, cy in circles:
        for j in range(centres.shape[0]):
            dx, dy = cx - centres[j, :, 0], cy - centres[j, :, 1]
            clear = jnp.sqrt(dx * dx + dy * dy + 1e-12) - settings.circle_radius - moving.radii[j]
            total = total + moving.mask[j] * _hinge2(settings.moving_margin - clear)
    return _sum_last(total)


def has_moving(problem: MPCProblem) -> jax.Array:
    """() bool: any moving disc present (the moving term is skipped at run time otherwise)."""
    return jnp.any(problem.moving.mask > 0)


def moving_obstacle_cost(controls, problem: MPCProblem, weights: CostWeights,
                         settings: CostSettings) -> jax.Array:
    """The weighted ``moving_obstacle`` term alone (shape ``controls.shape[:-2]``), always
    evaluated: for a gradient taken inside one ``lax.cond`` on :func:`has_moving` (a cond inside
    a differentiated cost costs two conds and their residuals per gradient, ~25 us on the
    solver's 4 x 30 refinement batch, measured)."""
    r = rollout_soa(problem.x0, controls[..., 0], controls[..., 1], settings.dt,
                    settings.w_abs_max)
    circles = _circle_xy(r.x, r.y, r.cos, r.sin, settings)
    return weights.moving_obstacle * _moving_penalty(circles, problem.moving, settings)


class TermInputs(NamedTuple):
    """What the terms read from one batch of rollouts, steps k = 1..N on the last axis
    (``pos_err``, ``head_err``: squared position and 2 (1 - cos) heading errors to the reference;
    ``via_*`` at the via steps; ``obstacle``, ``bounds``: the unweighted hinges per step;
    ``moving``: the summed moving-disc penalty, shaped like the batch)."""

    v: jax.Array
    w: jax.Array
    v_prev: jax.Array  # the previous step's v (the previous command at k = 0)
    w_prev: jax.Array
    pos_err: jax.Array
    head_err: jax.Array
    via_pos: jax.Array
    via_head: jax.Array
    via_mask: jax.Array
    obstacle: jax.Array
    bounds: jax.Array
    moving: jax.Array


def tracking_cost(t: TermInputs):
    return _sum_last(t.pos_err)


def effort_v_cost(t: TermInputs):
    return _sum_last(t.v * t.v)


def via_cost(t: TermInputs):
    return _sum_last(t.via_mask * t.via_pos)


def via_heading_cost(t: TermInputs):
    return _sum_last(t.via_mask * t.via_head)


def heading_cost(t: TermInputs):
    return _sum_last(t.head_err)


def effort_w_cost(t: TermInputs):
    return _sum_last(t.w * t.w)


def rate_v_cost(t: TermInputs):
    return _sum_last(jnp.square(t.v - t.v_prev))


def rate_w_cost(t: TermInputs):
    return _sum_last(jnp.square(t.w - t.w_prev))


def terminal_cost(t: TermInputs):
    return t.pos_err[..., -1]


def terminal_heading_cost(t: TermInputs):
    return t.head_err[..., -1]


def obstacle_cost(t: TermInputs):
    return _sum_last(t.obstacle)


def state_bounds_cost(t: TermInputs):
    return _sum_last(t.bounds)


def moving_term(t: TermInputs):
    return t.moving


# The cost terms in order: name -> (the CostWeights field that multiplies it, the unweighted
# term). cost_terms returns weights.<field> * term(inputs) for each row; every CostWeights
# field weighs exactly one term (tested).
TERMS = {
    "tracking": ("lambda_", tracking_cost),  # paper J1 + J2
    "effort_v": ("beta", effort_v_cost),  # paper J3
    "via": ("gamma", via_cost),  # paper J4 + J5
    "via_heading": ("via_heading", via_heading_cost),
    "heading": ("heading", heading_cost),
    "effort_w": ("omega", effort_w_cost),
    "rate_v": ("rate_v", rate_v_cost),
    "rate_w": ("rate_w", rate_w_cost),
    "terminal": ("terminal", terminal_cost),
    "terminal_heading": ("terminal_heading", terminal_heading_cost),
    "obstacle": ("obstacle", obstacle_cost),
    "state_bounds": ("state_bounds", state_bounds_cost),
    "moving_obstacle": ("moving_obstacle", moving_term),
}
TERM_NAMES = tuple(TERMS)
# The paper's own terms (eq. 4-5: J1 + J2, J3, J4 + J5 and the window's bounds, here a
# penalty); every other term is ours and switchable (controller.cost.terms.<term>, a field of
# jaxwheel.control.config.CostTermsConfig for each; controller/cost=paper: all off).
PAPER_TERMS = ("tracking", "effort_v", "via", "state_bounds")
EXTRA_TERMS = tuple(name for name in TERM_NAMES if name not in PAPER_TERMS)


def switched_weights(weights: CostWeights, terms) -> CostWeights:
    """``weights`` with the weight of every extra term that ``terms`` (a CostTermsConfig)
    switches off at zero (a zero weight removes the term from the cost and its gradient)."""
    off = [TERMS[name][0] for name in EXTRA_TERMS if not getattr(terms, name)]
    return weights._replace(**{k: jnp.zeros_like(getattr(weights, k)) for k in off})


# Up to this many sequences (leading batch size) the obstacle term looks all footprint circles up
# in one bilinear lookup (the circles concatenated along the time axis): fewer, larger XLA
# kernels, which is what a small batch's time is made of (the solver's 4 x 6 line-search trials
# and 4-row gradient: ~0.1-0.2 ms of a 2.7 ms solve, measured). Larger batches (the candidates,
# the 2000-rollout benchmark) are faster with one lookup per circle (5.9 vs 7.5 ms, measured).
_OBSTACLE_CONCAT_MAX_BATCH = 64


def cost_terms(
    controls: jax.Array, problem: MPCProblem, weights: CostWeights, settings: CostSettings,
    include_moving: bool = True,
) -> dict[str, jax.Array]:
    """Weighted cost terms, each of shape ``controls.shape[:-2]`` (leading axes broadcast).

    ``include_moving=False`` (static) leaves ``moving_obstacle`` at zero; the solver's gradient
    adds :func:`moving_obstacle_cost`'s separately.
    """
    v, w = controls[..., 0], controls[..., 1]
    r = rollout_soa(problem.x0, v, w, settings.dt, settings.w_abs_max)  # k = 1..N, (..., N)
    ref = problem.reference[1:]
    pos_err = jnp.square(r.x - ref[:, 0]) + jnp.square(r.y - ref[:, 1])
    # 2 (1 - cos(theta - theta_ref)) from the cosines/sines already computed.
    head_err = 2.0 * (1.0 - (r.cos * jnp.cos(ref[:, 2]) + r.sin * jnp.sin(ref[:, 2])))
    v_prev = jnp.concatenate([jnp.broadcast_to(problem.u_prev[0], v[..., :1].shape), v[..., :-1]],
                             axis=-1)
    w_prev = jnp.concatenate([jnp.broadcast_to(problem.u_prev[1], w[..., :1].shape), w[..., :-1]],
                             axis=-1)

    idx = np.asarray(settings.via_steps, dtype=int) - 1  # step s is entry s - 1 of the rollout
    vp = problem.via_poses
    via_pos = jnp.square(r.x[..., idx] - vp[:, 0]) + jnp.square(r.y[..., idx] - vp[:, 1])
    via_head = 2.0 * (1.0 - (r.cos[..., idx] * jnp.cos(vp[:, 2]) + r.sin[..., idx] * jnp.sin(vp[:, 2])))

    margin = settings.obstacle_margin if problem.margins is None else problem.margins[0]
    margin = step_margins(v, w, margin, settings.min_obstacle_margin, settings)  # (..., N) or ()
    radius = settings.part_radius
    if settings.footprint_model == "rectangle":
        clearance = _points_distance(problem.field, r, settings.part_offsets) - radius
        per_step = margin[..., None, :] if jnp.ndim(margin) else margin
        obstacle = jnp.sum(_hinge2(per_step - clearance), axis=-2)  # over the points
    elif int(np.prod(controls.shape[:-2])) <= _OBSTACLE_CONCAT_MAX_BATCH:
        parts = _points_xy(r.x, r.y, r.cos, r.sin, settings.part_offsets)
        cx = jnp.concatenate([c[0] for c in parts], axis=-1)  # (..., K N)
        cy = jnp.concatenate([c[1] for c in parts], axis=-1)
        clearance = field_distance_xy(problem.field, cx, cy) - radius
        if jnp.ndim(margin):
            margin = jnp.concatenate([margin] * len(parts), axis=-1)
        obstacle = _hinge2(margin - clearance)
    else:
        obstacle = 0.0
        for fc, fr in _circle_grid(problem.field, r, settings):
            clearance = field_distance_grid(problem.field, fc, fr) - radius
            obstacle = obstacle + _hinge2(margin - clearance)
    lo = problem.state_lo + settings.bounds_margin
    hi = problem.state_hi - settings.bounds_margin
    bounds = (_hinge2(lo[0] - r.x) + _hinge2(r.x - hi[0]) + _hinge2(lo[1] - r.y)
              + _hinge2(r.y - hi[1]))

    batch = controls.shape[:-2]
    if include_moving:
        # The circles are placed inside the branch: as operands of the cond they would be
        # materialised on every call, people or not (~0.1 ms of the 261-candidate evaluation).
        moving = jax.lax.cond(
            has_moving(problem),
            lambda q: _moving_penalty_per_disc(_circle_xy(*q, settings), problem.moving,
                                               settings),
            lambda q: jnp.zeros(batch, r.x.dtype),
            (r.x, r.y, r.cos, r.sin),
        )
    else:
        moving = jnp.zeros(batch, r.x.dtype)
    inputs = TermInputs(v=v, w=w, v_prev=v_prev, w_prev=w_prev, pos_err=pos_err,
                        head_err=head_err, via_pos=via_pos, via_head=via_head,
                        via_mask=problem.via_mask, obstacle=obstacle, bounds=bounds,
                        moving=moving)
    return {name: getattr(weights, weight) * term(inputs)
            for name, (weight, term) in TERMS.items()}


def total_cost(controls, problem: MPCProblem, weights: CostWeights, settings: CostSettings):
    """Sum of :func:`cost_terms` (shape ``controls.shape[:-2]``)."""
    terms = cost_terms(controls, problem, weights, settings)
    return sum(terms.values())


def mpc_cost(controls, problem: MPCProblem, weights: CostWeights, settings: CostSettings):
    """The MPC cost of one control sequence (N, 2): ``(total, {term: weighted value})``."""
    terms = cost_terms(controls, problem, weights, settings)
    return sum(terms.values()), terms
