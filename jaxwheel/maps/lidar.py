"""Simulated 2-D LiDAR: exact ray casting on an occupancy grid in JAX, and 3-D cloud -> 2-D scan.

Ray casting is exact for the cell model (a beam stops where it first enters an occupied cell):
every cell a ray visits after its start cell is entered through a vertical grid line
(x = integer) or a horizontal one (y = integer), and the n-th crossing of each family has a
closed form. A coarse level (block x block tiles) is crossed first in one vectorised pass; only
tiles holding obstacles are then searched crossing by crossing, one tile per family per ray per
step of a ``lax.while_loop`` that ends when every ray is resolved. Everything is vectorised over
beams and compiled once per (grid shape, number of beams). Tested against an independent
per-beam Amanatides-Woo traversal in float64. For a static map, :func:`prepare_raycast` builds
a distance field once and :func:`raycast_prepared` sphere-traces it to reach each ray's first
hit sooner, then runs the same exact crossing search, so its ranges equal :func:`raycast`'s.

Range conventions (ROS LaserScan-like, but always finite so jit code needs no masking):
a beam that hits nothing within ``range_max`` reports exactly ``range_max``; a hit closer than
``range_min`` (or a sensor inside an obstacle) reports ``range_min``. Cells outside the grid
are free. The sensor should lie inside the grid.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxwheel.maps.config import LidarConfig

# Safety margin (cells) subtracted from distance-field bounds against float32 rounding.
_TRACE_MARGIN_CELLS = 0.01


def beam_angles(cfg: LidarConfig) -> jnp.ndarray:
    """Beam angles (rad, sensor frame) of a scan: angle_min + i * angle_increment."""
    return jnp.asarray(
        math.radians(cfg.angle_min_deg) + cfg.angle_increment * np.arange(cfg.n_beams),
        dtype=jnp.float32,
    )


def lidar_pose(robot_pose, mount=(0.0, 0.0, 0.0)) -> jnp.ndarray:
    """World pose (x, y, theta) of the sensor: robot pose (..., 3) composed with the mount.

    ``mount`` = (x, y, yaw) of the sensor in the robot frame (base_link), plain floats.
    """
    robot_pose = jnp.asarray(robot_pose)
    mx, my, myaw = (float(v) for v in mount)
    x, y, th = robot_pose[..., 0], robot_pose[..., 1], robot_pose[..., 2]
    c, s = jnp.cos(th), jnp.sin(th)
    theta = th + myaw
    # atan2 form, not jaxwheel.angles.wrap: sim.episode mirrors it on the host bit for bit.
    theta = jnp.arctan2(jnp.sin(theta), jnp.cos(theta))
    return jnp.stack([x + c * mx - s * my, y + s * mx + c * my, theta], axis=-1)


def max_crossings(shape: tuple[int, int], resolution: float, range_max: float) -> int:
    """Static number of grid lines per family a ray can cross: within range or inside the grid."""
    in_range = math.ceil(range_max / resolution) + 2
    return int(max(1, min(in_range, max(shape) + 1)))


def _beam_crossings(p, direction, first_x, first_y, n_lines: int):
    """Crossings ``first .. first + n_lines - 1`` of rays from p with each family of grid lines.

    p: (2,) in cell units (x = col, y = row); direction: (B, 2) unit vectors; first_x, first_y:
    () or (B, 1) int32, the first crossing index per family (vertical, horizontal lines).
    Returns t (B, 2n) distances in cells to each crossing (>= 1e20 where the ray is parallel to
    that family) and the (row, col) of the cell entered there.
    """
    ar = jnp.arange(n_lines, dtype=jnp.int32)[None, :]
    t_x, row_x, col_x = _family(p[0], p[1], direction[:, 0:1], direction[:, 1:2], first_x + ar)
    t_y, col_y, row_y = _family(p[1], p[0], direction[:, 1:2], direction[:, 0:1], first_y + ar)
    t = jnp.concatenate([t_x, t_y], axis=1)
    rows = jnp.concatenate([row_x, row_y], axis=1)
    cols = jnp.concatenate([col_x, col_y], axis=1)
    return t, rows, cols


def _family(pa, pb, da, db, i):
    """Crossings i (int) of rays with the lines a = k; returns t, the b-index and the a-index.

    Going +a the first line is floor(pa) + 1, going -a floor(pa) (a ray starting exactly on a
    line going -a enters the neighbouring cell at t = 0). A ray parallel to the family gets
    step +1 and a huge inverse, so its crossings lie beyond any range.
    """
    forward = da >= 0
    step = jnp.where(forward, 1.0, -1.0)
    base = jnp.floor(pa) + jnp.where(forward, 1.0, 0.0)
    inv = jnp.where(da == 0, 1e30, 1.0 / jnp.where(da == 0, 1.0, da))
    k = base + step * i.astype(pa.dtype)
    t = (k - pa) * inv
    b_at = pb + t * db
    # The cell just after the crossing: through an exact grid corner that is the diagonal one.
    b_idx = jnp.where(db >= 0, jnp.floor(b_at), jnp.ceil(b_at) - 1)
    a_idx = jnp.where(forward, k, k - 1)
    return t, b_idx, a_idx


def _lines_before(p, direction, t):
    """Per family, how many grid lines each ray crosses strictly before distance t (B,), minus 1.

    Used to resume the fine search at a coarse hit; one line of slack absorbs rounding.
    """
    px, py = p[0], p[1]
    tt = jnp.where(jnp.isfinite(t), t, 0.0)
    x, y = px + tt * direction[:, 0], py + tt * direction[:, 1]
    nx = jnp.where(direction[:, 0] > 0, jnp.ceil(x) - jnp.floor(px) - 1, jnp.floor(px) - jnp.floor(x))
    ny = jnp.where(direction[:, 1] > 0, jnp.ceil(y) - jnp.floor(py) - 1, jnp.floor(py) - jnp.floor(y))
    first_x = jnp.maximum(nx - 1, 0).astype(jnp.int32)[:, None]
    first_y = jnp.maximum(ny - 1, 0).astype(jnp.int32)[:, None]
    return first_x, first_y


def _sensor_in_cells(origin, resolution, sensor_pose, angles):
    """Sensor position in cell units (x=col, y=row) and beam directions in the grid frame."""
    ox, oy, oyaw = origin[0], origin[1], origin[2]
    c, s = jnp.cos(oyaw), jnp.sin(oyaw)
    dx, dy = sensor_pose[0] - ox, sensor_pose[1] - oy
    p = jnp.stack([c * dx + s * dy, -s * dx + c * dy]) / resolution
    phi = sensor_pose[2] - oyaw + angles
    return p, jnp.stack([jnp.cos(phi), jnp.sin(phi)], axis=-1)


def _exit_distance(p, direction, shape):
    """Distance (cells) along each ray to where it leaves the grid box (slab method)."""
    h, w = shape
    out = []
    for axis, size in ((0, w), (1, h)):
        d = direction[:, axis]
        safe_d = jnp.where(d == 0, 1.0, d)
        far = jnp.where(d > 0, (size - p[axis]) / safe_d, (0.0 - p[axis]) / safe_d)
        out.append(jnp.where(d == 0, jnp.inf, far))
    return jnp.minimum(out[0], out[1])


def _lookup(table, rows, cols):
    """table[rows, cols] of a uint8 table; cells outside the grid read as free (0)."""
    h, w = table.shape
    inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
    r = jnp.clip(rows, 0, h - 1).astype(jnp.int32)
    c = jnp.clip(cols, 0, w - 1).astype(jnp.int32)
    vals = table.reshape(-1).at[r * w + c].get(mode="promise_in_bounds")
    return inside & (vals > 0)


def _window_hits(occ, p, direction, t_from, window: int):
    """Nearest hit among ``window`` crossings per family starting just before t_from, and the
    distance up to which every entered cell was examined."""
    # Materialise the start indices: XLA may otherwise recompute them separately for the
    # crossing distances and for the cells, with different rounding when t_from lies exactly
    # on a grid line, and pair a distance with the neighbouring crossing's cell.
    fx, fy = jax.lax.optimization_barrier(_lines_before(p, direction, t_from))
    tt, rows, cols = _beam_crossings(p, direction, fx, fy, window)
    hit = _lookup(occ, rows, cols)
    t_h = jnp.min(jnp.where(hit, tt, jnp.inf), axis=1)
    t_w = jnp.minimum(tt[:, window - 1], tt[:, 2 * window - 1])
    return t_h, t_w


def _walk(occ, p, direction, t0, done, limit, window: int):
    """Exact fallback: examine ``window`` crossings per family per step from t0 until a hit."""

    def body(state):
        t, t_hit, done = state
        t_h, t_w = _window_hits(occ, p, direction, t, window)
        found = t_h <= t_w
        t_hit = jnp.where(done | ~found, t_hit, t_h)
        return t_w, t_hit, done | found | (t_w > limit)

    init = (jnp.where(done, 0.0, t0), jnp.full_like(t0, jnp.inf), done | (t0 > limit))
    return jax.lax.while_loop(lambda st: ~jnp.all(st[2]), body, init)[1]


def _first_hit(occ, p, direction, block: int, t_limit):
    """Distance (cells) to the first occupied cell entered by each ray; inf if none by t_limit.

    Level 1: the crossings of each ray with a coarse grid of block x block tiles ("does the
    tile hold an obstacle?"); each family's crossings come in increasing distance, so the m-th
    obstacle tile entered through a vertical (horizontal) line is found by counting.
    Level 2: obstacle tiles are searched exactly, one per family per ray per step (a ray
    crosses at most block + 1 lines per family inside a tile). All obstacle tiles entered
    before the nearer of the two next unsearched entries have been searched, so a ray is
    resolved once its best hit precedes that; most rays resolve in the first step.
    """
    h, w = occ.shape
    limit = jnp.minimum(t_limit, _exit_distance(p, direction, (h, w)))
    n_beams = direction.shape[0]
    if block <= 1:
        t0 = jnp.zeros((n_beams,), p.dtype)
        return _walk(occ, p, direction, t0, limit < 0, limit, 32)

    hb, wb = -(-h // block), -(-w // block)
    padded = jnp.zeros((hb * block, wb * block), dtype=jnp.uint8).at[:h, :w].set(occ)
    coarse = padded.reshape(hb, block, wb, block).max(axis=(1, 3))
    pc = p / block
    n_coarse = max(hb, wb) + 1
    tc, rows, cols = _beam_crossings(pc, direction, 0, 0, n_coarse)
    tc = tc * block
    occupied = _lookup(coarse, rows, cols) & (tc <= limit[:, None])
    # Per family (vertical lines, then horizontal) the entries come in increasing distance.
    t_fam = jnp.stack([tc[:, :n_coarse], tc[:, n_coarse:]], axis=1)  # (B, 2, n)
    occ_fam = jnp.stack([occupied[:, :n_coarse], occupied[:, n_coarse:]], axis=1)
    idx = jnp.arange(n_coarse, dtype=jnp.int32)

    def next_entry(after):
        """Index and distance of each family's next obstacle-tile entry after index ``after``."""
        cand = occ_fam & (idx > after[..., None])
        j = jnp.argmax(cand, axis=2).astype(jnp.int32)
        found = jnp.take_along_axis(cand, j[..., None], axis=2)[..., 0]
        t = jnp.take_along_axis(t_fam, j[..., None], axis=2)[..., 0]
        return jnp.where(found, j, n_coarse), jnp.where(found, t, jnp.inf)

    start_tile = _lookup(coarse, jnp.floor(pc[1]), jnp.floor(pc[0]))
    rep_dir = jnp.repeat(direction, 2, axis=0)

    def search(t_from, rep):
        finite = jnp.isfinite(t_from)
        t_h, _ = _window_hits(occ, p, rep, jnp.where(finite, t_from, 0.0), block + 2)
        return jnp.where(finite, t_h, jnp.inf)

    def body(state):
        j, t_from, t_best = state  # (B, 2): the next unsearched obstacle tile of each family
        t_h = search(t_from.reshape(-1), rep_dir).reshape(n_beams, 2)
        j_next, t_next = next_entry(j)
        return j_next, t_next, jnp.minimum(t_best, jnp.min(t_h, axis=1))

    def cond(state):
        _, t_from, t_best = state
        return jnp.any(t_best > jnp.min(t_from, axis=1))

    t0 = search(jnp.where(start_tile, 0.0, jnp.inf) * jnp.ones((n_beams,), p.dtype), direction)
    j0, t_first = next_entry(jnp.full((n_beams, 2), -1, jnp.int32))
    state = (j0, t_first, t0)
    return jax.lax.while_loop(cond, body, state)[2]


@functools.partial(jax.jit, static_argnames=("block",))
def _raycast(occ, origin, resolution, sensor_pose, angles, range_min, range_max, block):
    dtype = angles.dtype
    occ = (occ > 0).astype(jnp.uint8)
    resolution = jnp.asarray(resolution, dtype)
    p, direction = _sensor_in_cells(
        jnp.asarray(origin, dtype), resolution, jnp.asarray(sensor_pose, dtype), angles
    )
    # One rounding of the sensor position and directions for every consumer (see _window_hits).
    p, direction = jax.lax.optimization_barrier((p, direction))
    t_hit = _first_hit(occ, p, direction, block, range_max / resolution)
    start_occupied = _lookup(occ, jnp.floor(p[1]), jnp.floor(p[0]))
    t_hit = jnp.where(start_occupied, 0.0, t_hit)
    r = t_hit * resolution
    r = jnp.where(r > range_max, range_max, r)
    return jnp.maximum(r, range_min).astype(dtype)


def _caller_arrays(origin, sensor_pose, angles):
    """One argument signature for every caller (tuples, numpy, Python floats) -> one compile:
    floating angles (float32 unless given), origin and pose in the angles' dtype."""
    angles = angles if isinstance(angles, jax.Array) else jnp.asarray(angles, jnp.float32)
    if not jnp.issubdtype(angles.dtype, jnp.floating):
        angles = angles.astype(jnp.float32)
    dtype = angles.dtype
    origin = origin if isinstance(origin, jax.Array) else np.asarray(origin, dtype)
    sensor_pose = sensor_pose if isinstance(sensor_pose, jax.Array) else np.asarray(sensor_pose, dtype)
    return origin, sensor_pose, angles


def raycast(
    grid_occ,
    origin,
    resolution: float,
    sensor_pose,
    angles,
    range_min: float,
    range_max: float,
    block: int = 8,
) -> jnp.ndarray:
    """Exact ranges (metres) of beams from ``sensor_pose`` (x, y, theta) on an occupancy grid.

    grid_occ: (H, W) bool/uint8 mask, nonzero = obstacle, row 0 at the smallest y; origin
    (x, y, yaw) of cell (0, 0)'s lower-left corner; angles (B,) beam angles (rad) in the
    sensor frame. Returns (B,) ranges in [range_min, range_max] (see the module docstring).
    ``block`` (tile size of the coarse level, 1 = plain walk) only trades speed. Pure JAX;
    compiled once per (grid shape, number of beams, dtype, block).
    """
    occ = grid_occ if isinstance(grid_occ, jax.Array) else jnp.asarray(grid_occ)
    if occ.ndim != 2:
        raise ValueError(f"raycast: grid_occ must be 2-D, got shape {occ.shape}")
    origin, sensor_pose, angles = _caller_arrays(origin, sensor_pose, angles)
    return _raycast(
        occ,
        origin,
        np.asarray(resolution, angles.dtype),
        sensor_pose,
        angles,
        np.asarray(range_min, angles.dtype),
        np.asarray(range_max, angles.dtype),
        block=int(block),
    )


class RaycastMap(NamedTuple):
    """A static occupancy grid prepared for :func:`raycast_prepared` (build with
    :func:`prepare_raycast`). occ: (H, W) uint8; vertex_dist: (H + 1, W + 1) float32, the
    exact Euclidean distance (cells) from each grid vertex to the nearest occupied cell;
    resolution: () metres per cell."""

    occ: jnp.ndarray
    vertex_dist: jnp.ndarray
    resolution: jnp.ndarray


def prepare_raycast(grid_occ, resolution: float) -> RaycastMap:
    """Precompute the distance field of a static map once (NumPy/SciPy, not jitted).

    The nearest point of an occupied cell to a grid vertex is itself a vertex (cell edges lie
    on integer lines), so the EDT over vertices touching an occupied cell is exact there.
    """
    from scipy import ndimage

    occ = np.asarray(grid_occ) > 0
    if occ.ndim != 2:
        raise ValueError(f"prepare_raycast: grid_occ must be 2-D, got shape {occ.shape}")
    if not resolution > 0:
        raise ValueError(f"prepare_raycast: resolution must be > 0, got {resolution}")
    h, w = occ.shape
    touched = np.zeros((h + 1, w + 1), bool)
    for dr in (0, 1):
        for dc in (0, 1):
            touched[dr : dr + h, dc : dc + w] |= occ
    if touched.any():
        dist = ndimage.distance_transform_edt(~touched)
    else:
        dist = np.full((h + 1, w + 1), float(h + w + 2))  # no obstacle: any bound past the grid
    return RaycastMap(
        jnp.asarray(occ, jnp.uint8), jnp.asarray(dist, jnp.float32),
        jnp.asarray(resolution, jnp.float32),
    )


def _free_radius(vertex_dist, q, margin):
    """Lower bound (cells) on the distance from points q (B, 2) to any occupied cell.

    Clamping to the grid box is non-expansive and every obstacle lies in the box, so the
    bound at the clamped point holds; the distance function is 1-Lipschitz, so the nearest
    vertex's distance minus the offset to it is a bound. ``margin`` absorbs float rounding.
    """
    hv, wv = vertex_dist.shape
    x = jnp.clip(q[:, 0], 0.0, wv - 1.0)
    y = jnp.clip(q[:, 1], 0.0, hv - 1.0)
    vx, vy = jnp.round(x), jnp.round(y)
    idx = vy.astype(jnp.int32) * wv + vx.astype(jnp.int32)
    d = vertex_dist.reshape(-1).at[idx].get(mode="promise_in_bounds")
    return jnp.maximum(d - jnp.hypot(x - vx, y - vy) - margin, 0.0)


def _traced_first_hit(occ, vertex_dist, p, direction, t_limit, n_sphere: int, window: int,
                      n_tail: int, margin):
    """Exact first-hit distance (cells; inf if none by t_limit) using the distance field.

    ``n_sphere`` sphere-tracing steps jump each ray over free space to a point that is still
    before its first hit. Then each step examines ``window`` crossings per family from there
    (exactly as the plain walk) and, when a window holds no hit, jumps again by the field from
    the end of it. Every jump is a proven lower bound on the hit, so the result is the exact
    one whatever ``n_sphere`` is; grazing rays merely take more steps. After one step on all
    rays the few unresolved ones are gathered ``n_tail`` at a time and walked on their own.
    """
    limit = jnp.minimum(t_limit, _exit_distance(p, direction, occ.shape))

    def jump(t, dirs):
        return t + _free_radius(vertex_dist, p[None, :] + t[:, None] * dirs, margin)

    def step(state, dirs, lim):
        t, t_hit, done = state
        t_h, t_w = _window_hits(occ, p, dirs, t, window)
        found = t_h <= t_w
        t_hit = jnp.where(done | ~found, t_hit, t_h)
        done = done | found | (t_w > lim)
        return jnp.where(done, t, jump(t_w, dirs)), t_hit, done

    t0 = jax.lax.fori_loop(0, n_sphere, lambda _, t: jump(t, direction), jnp.zeros_like(limit))
    state = (t0, jnp.full_like(t0, jnp.inf), (limit < 0) | (t0 > limit))
    state = step(state, direction, limit)
    n_beams = direction.shape[0]
    n_tail = min(n_tail, n_beams)

    def tail(state):
        t, t_hit, done = state
        (idx,) = jnp.nonzero(~done, size=n_tail, fill_value=n_beams)
        valid = idx < n_beams
        safe = jnp.where(valid, idx, 0)
        sub = (t[safe], t_hit[safe], done[safe] | ~valid)
        dirs, lim = direction[safe], limit[safe]
        sub = jax.lax.while_loop(lambda st: ~jnp.all(st[2]), lambda st: step(st, dirs, lim), sub)
        # Padding entries point past the end and are dropped by the scatter.
        return tuple(a.at[idx].set(b, mode="drop") for a, b in zip(state, sub, strict=True))

    return jax.lax.while_loop(lambda st: ~jnp.all(st[2]), tail, state)[1]


@functools.partial(jax.jit, static_argnames=("n_sphere", "window", "n_tail"))
def _raycast_prepared(rmap, origin, sensor_pose, angles, range_min, range_max, n_sphere, window,
                      n_tail):
    dtype = angles.dtype
    resolution = rmap.resolution.astype(dtype)
    p, direction = _sensor_in_cells(
        jnp.asarray(origin, dtype), resolution, jnp.asarray(sensor_pose, dtype), angles
    )
    # One rounding of the sensor position and directions for every consumer (see _window_hits).
    p, direction = jax.lax.optimization_barrier((p, direction))
    t_hit = _traced_first_hit(rmap.occ, rmap.vertex_dist.astype(dtype), p, direction,
                              range_max / resolution, n_sphere, window, n_tail,
                              _TRACE_MARGIN_CELLS)
    start_occupied = _lookup(rmap.occ, jnp.floor(p[1]), jnp.floor(p[0]))
    t_hit = jnp.where(start_occupied, 0.0, t_hit)
    r = t_hit * resolution
    r = jnp.where(r > range_max, range_max, r)
    return jnp.maximum(r, range_min).astype(dtype)


def raycast_prepared(
    rmap: RaycastMap,
    origin,
    sensor_pose,
    angles,
    range_min: float,
    range_max: float,
    n_sphere: int = 12,
    window: int = 8,
    n_tail: int = 32,
) -> jnp.ndarray:
    """:func:`raycast` on a map prepared by :func:`prepare_raycast`: the same exact ranges
    (same crossing arithmetic), faster on static maps by sphere tracing the distance field.

    ``n_sphere`` (field jumps before the exact search), ``window`` (crossings per family
    examined per loop step) and ``n_tail`` (rays walked together once most are resolved) only
    trade speed. Compiled once per (grid shape, beams, dtype).
    """
    origin, sensor_pose, angles = _caller_arrays(origin, sensor_pose, angles)
    return _raycast_prepared(
        rmap,
        origin,
        sensor_pose,
        angles,
        np.asarray(range_min, angles.dtype),
        np.asarray(range_max, angles.dtype),
        n_sphere=int(n_sphere),
        window=int(window),
        n_tail=int(n_tail),
    )


def add_range_noise(key, ranges, noise_std: float, range_min: float, range_max: float):
    """Gaussian range noise on returns only; no-return beams stay exactly at range_max."""
    noisy = ranges + noise_std * jax.random.normal(key, ranges.shape, dtype=ranges.dtype)
    noisy = jnp.clip(noisy, range_min, range_max)
    return jnp.where(ranges >= range_max, range_max, noisy)


def simulate_scan(key, grid_occ, origin, resolution: float, sensor_pose, cfg: LidarConfig):
    """One noisy scan with the beams of ``cfg`` (see :func:`beam_angles`); returns (angles, ranges).

    The noise is drawn from ``key`` (N(0, cfg.noise_std) per returning beam).
    """
    angles = beam_angles(cfg)
    ranges = raycast(grid_occ, origin, resolution, sensor_pose, angles, cfg.range_min, cfg.range_max)
    if cfg.noise_std > 0:
        ranges = add_range_noise(key, ranges, cfg.noise_std, cfg.range_min, cfg.range_max)
    return angles, ranges
