"""Log-odds occupancy mapping from 2-D scans: build the grid of an unknown world while driving.

Pure functional core (:class:`MapperState`, :func:`mapper_init`, :func:`mapper_update`,
:func:`mapper_to_grid`) plus a small stateful wrapper, :class:`OccupancyMapper`.

Per scan, each cell is updated at most once (as in OctoMap's scan insertion): the cell a return
lands in once pushed ``hit_offset_m`` into its surface (:mod:`jaxwheel.maps.surface`) is a hit
(log-odds + logit(prob_hit)), every other cell a beam passes through before its measured range
is a miss (+ logit(prob_miss)); a cell that is both in one scan counts as a hit, unless the
push moved the hit there from another cell (why: :class:`MapperConfig`). Beams that
report ``range_max`` (no return) clear up to ``max_range`` but mark nothing; returns closer
than ``range_min`` are ignored; returns beyond ``max_range`` only clear up to ``max_range``.
Beam traversal reuses the LiDAR's exact grid-line crossings, so every cell a beam touches is
updated, with a static number of crossings per beam (one compile per grid shape and scan size).
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxwheel.maps.config import LidarConfig, MapperConfig, hit_offset_cells
from jaxwheel.maps.grid import FREE, OCCUPIED, UNKNOWN, GridGeometry, OccupancyGrid
from jaxwheel.maps.lidar import _beam_crossings, _sensor_in_cells, max_crossings
from jaxwheel.maps.surface import push_directions

# Nudge (cells) past a return's end point: exact ranges end on the hit cell's face.
_END_NUDGE = 1e-3


def _logit(p: float) -> float:
    return math.log(p / (1.0 - p))


class MapperState(NamedTuple):
    """A pytree: ``log_odds`` (H, W) float32, row 0 at the smallest y."""

    log_odds: jnp.ndarray


class _SensorModel(NamedTuple):
    """Log-odds increments and clamps derived from a MapperConfig (traced, not static)."""

    hit: jnp.ndarray
    miss: jnp.ndarray
    prior: jnp.ndarray
    lo: jnp.ndarray
    hi: jnp.ndarray


def _sensor_model(cfg: MapperConfig) -> _SensorModel:
    return _sensor_model_of(cfg.prob_hit, cfg.prob_miss, cfg.prob_prior, cfg.clamp_min_prob,
                            cfg.clamp_max_prob)


@functools.lru_cache(maxsize=32)
def _sensor_model_of(hit: float, miss: float, prior: float, lo: float, hi: float) -> _SensorModel:
    # numpy scalars, built once per config: jnp scalars would be one eager XLA conversion each
    # per scan (~35 us apiece, measured), while jit takes numpy inputs on its fast path.
    f = np.float32
    return _SensorModel(hit=f(_logit(hit)), miss=f(_logit(miss)), prior=f(_logit(prior)),
                        lo=f(_logit(lo)), hi=f(_logit(hi)))


def mapper_init(shape: tuple[int, int], cfg: MapperConfig | None = None) -> MapperState:
    """An all-unknown map: every cell at the prior log-odds."""
    cfg = MapperConfig() if cfg is None else cfg
    return MapperState(jnp.full(tuple(shape), _logit(cfg.prob_prior), dtype=jnp.float32))


@functools.partial(jax.jit, static_argnames=("n_lines", "normal_beams"))
def _update(log_odds, origin, resolution, sensor_pose, angles, ranges, limits, model, n_lines,
            normal_beams):
    h, w = log_odds.shape
    range_min, range_max, max_range, hit_offset = limits[0], limits[1], limits[2], limits[3]
    p, direction = jax.lax.optimization_barrier(
        _sensor_in_cells(origin, resolution, sensor_pose, angles)
    )
    valid = jnp.isfinite(ranges) & (ranges >= range_min)
    is_return = valid & (ranges < range_max) & (ranges <= max_range)
    clear_to = jnp.where(valid, jnp.minimum(ranges, max_range), 0.0) / resolution  # cells

    t, rows, cols = _beam_crossings(p, direction, 0, 0, n_lines)
    inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
    passed = inside & (t < clear_to[:, None] - _END_NUDGE)
    flat = jnp.where(passed, rows * w + cols, h * w).astype(jnp.int32)
    start_r, start_c = jnp.floor(p[1]), jnp.floor(p[0])
    start_in = (start_r >= 0) & (start_r < h) & (start_c >= 0) & (start_c < w) & jnp.any(valid)
    start = jnp.where(start_in, start_r * w + start_c, h * w).astype(jnp.int32)
    flat = jnp.concatenate([flat.reshape(-1), start[None]])
    passes = jnp.zeros((h * w,), dtype=jnp.int32).at[flat].add(1, mode="drop")

    push = direction
    if normal_beams > 0:
        points = p[None, :] + clear_to[:, None] * direction
        push = push_directions(jnp, points, direction, is_return, normal_beams, limits[4])
    at_return = p[None, :] + (clear_to + _END_NUDGE)[:, None] * direction
    end = at_return + hit_offset * push
    end_r, end_c = jnp.floor(end[:, 1]), jnp.floor(end[:, 0])
    pushed = (jnp.floor(at_return[:, 1]) != end_r) | (jnp.floor(at_return[:, 0]) != end_c)
    end_in = (end_r >= 0) & (end_r < h) & (end_c >= 0) & (end_c < w) & is_return
    end_flat = jnp.where(end_in, end_r * w + end_c, h * w).astype(jnp.int32)
    no_cell = jnp.int32(h * w)
    own = jnp.zeros((h * w,), dtype=bool).at[jnp.where(pushed, no_cell, end_flat)].set(
        True, mode="drop")
    moved = jnp.zeros((h * w,), dtype=bool).at[jnp.where(pushed, end_flat, no_cell)].set(
        True, mode="drop")
    # A return's own cell wins over passes; a hit the offset pushed into another cell only if
    # no beam of this scan passed that cell (see MapperConfig.hit_offset_m).
    hit = own | (moved & (passes == 0))
    touched = own | moved | (passes > 0)
    delta = jnp.where(hit, model.hit - model.prior,
                      jnp.where(touched, model.miss - model.prior, 0.0))
    updated = jnp.clip(log_odds + delta.reshape(h, w), model.lo, model.hi)
    # Cells this scan did not touch keep their value exactly (no clamping of the prior).
    return jnp.where(touched.reshape(h, w), updated, log_odds)


def mapper_update(
    state: MapperState,
    sensor_pose,
    angles,
    ranges,
    geometry: GridGeometry,
    cfg: MapperConfig | None = None,
    range_min: float = 0.0,
    range_max: float = math.inf,
) -> MapperState:
    """Insert one scan taken from ``sensor_pose`` (x, y, theta, world) into the map.

    angles (B,) in the sensor frame, ranges (B,) metres; ``range_max`` is the sensor's
    no-return value (ranges >= it clear but do not mark). Returns the new state.
    """
    cfg = MapperConfig() if cfg is None else cfg
    if tuple(state.log_odds.shape) != tuple(geometry.shape):
        raise ValueError(
            f"mapper_update: state shape {tuple(state.log_odds.shape)} != geometry shape "
            f"{tuple(geometry.shape)}"
        )
    reach = min(cfg.max_range, range_max)
    n_lines = max_crossings(geometry.shape, geometry.resolution, reach)
    f32 = np.float32  # host arrays: converted by jit's dispatch, no eager XLA op per input
    log_odds = _update(
        state.log_odds,
        np.asarray(geometry.origin, f32),
        f32(geometry.resolution),
        np.asarray(sensor_pose, f32),
        np.asarray(angles, f32),
        np.asarray(ranges, f32),
        np.asarray([range_min, min(range_max, 1e30), cfg.max_range,
                    hit_offset_cells(cfg, float(geometry.resolution)),
                    cfg.normal_max_gap_m / float(geometry.resolution)], f32),
        _sensor_model(cfg),
        n_lines=n_lines,
        normal_beams=int(cfg.normal_beams),
    )
    return MapperState(log_odds)


def mapper_to_grid(
    state: MapperState, geometry: GridGeometry, cfg: MapperConfig | None = None
) -> OccupancyGrid:
    """Threshold the log-odds: 100 occupied, 0 free, -1 unknown (between the thresholds)."""
    cfg = MapperConfig() if cfg is None else cfg
    lo = np.asarray(state.log_odds)
    data = np.full(lo.shape, UNKNOWN, dtype=np.int8)
    data[lo >= _logit(cfg.occupied_prob)] = OCCUPIED
    data[lo <= _logit(cfg.free_prob)] = FREE
    return OccupancyGrid(data, geometry.resolution, geometry.origin)


def probabilities(state: MapperState) -> np.ndarray:
    """Occupancy probability of each cell (float32)."""
    return np.asarray(jax.nn.sigmoid(state.log_odds))


class OccupancyMapper:
    """Convenience wrapper holding the state, the grid geometry, the beam angles and configs.

    ``OccupancyMapper(grid_or_geometry, cfg, angles, lidar)``: the cells of an OccupancyGrid
    (its contents are ignored) or a GridGeometry; ``angles`` (B,) the scan's beam angles and
    ``lidar`` a LidarConfig (for range_min / range_max), both optional.
    """

    def __init__(
        self,
        grid: OccupancyGrid | GridGeometry,
        cfg: MapperConfig | None = None,
        angles=None,
        lidar: LidarConfig | None = None,
    ) -> None:
        self.geometry = grid.geometry if isinstance(grid, OccupancyGrid) else grid
        self.cfg = MapperConfig() if cfg is None else cfg
        self.angles = None if angles is None else np.asarray(angles, np.float32)
        self.range_min = 0.0 if lidar is None else float(lidar.range_min)
        self.range_max = math.inf if lidar is None else float(lidar.range_max)
        self.state = mapper_init(self.geometry.shape, self.cfg)

    def reset(self) -> None:
        self.state = mapper_init(self.geometry.shape, self.cfg)

    def update(self, ranges, sensor_pose, angles=None) -> None:
        """Insert one scan (ranges (B,), sensor pose (x, y, theta); angles default to init's)."""
        angles = self.angles if angles is None else angles
        if angles is None:
            raise ValueError("OccupancyMapper.update: no beam angles given (pass angles=...)")
        self.state = mapper_update(
            self.state,
            sensor_pose,
            angles,
            ranges,
            self.geometry,
            self.cfg,
            self.range_min,
            self.range_max,
        )

    def grid(self) -> OccupancyGrid:
        """The current map: 100 occupied, 0 free, -1 unknown."""
        return mapper_to_grid(self.state, self.geometry, self.cfg)
