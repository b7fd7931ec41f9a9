"""Scan insertion into a log-odds map in place, compiled with numba: the simulator's mapper.

Same sensor model and cell rules as :func:`jaxwheel.maps.mapper.mapper_update` (the JAX mapper,
pure and jit-able): per scan each cell is updated at most once, the cell ``hit_offset_m`` past
a return along its beam is a hit, every other cell a beam enters before its measured range (and
the sensor's own cell) a miss, and a cell that is both counts as a hit. Beams cross grid lines
by the same closed form (the n-th crossing of each family of lines), but each beam stops at its
own range, instead of the JAX mapper's static number of crossings per beam scattered into a
window; and only the cells a scan touched are written, in the log-odds and in the thresholded
int8 grid alike.

Arithmetic is float64 (the JAX mapper's is float32), so the two agree cell for cell except
where a beam passes within rounding of a grid corner (tested on real maps).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from jaxwheel.maps.config import MapperConfig, hit_offset_cells
from jaxwheel.maps.grid import FREE, OCCUPIED, UNKNOWN, GridGeometry

# Nudge (cells) past a return's end point, as in the JAX mapper: exact ranges end on a face.
_END_NUDGE = 1e-3


def _logit(p: float) -> float:
    return math.log(p / (1.0 - p))


@numba.njit(cache=True, nogil=True, inline="always")
def _touch(r, c, h, w, stamp, scan_id, touched, n_touched):
    """Record cell (r, c) as passed by this scan (once); returns the new count."""
    if 0 <= r < h and 0 <= c < w:
        i = r * w + c
        if stamp[i] != scan_id:
            stamp[i] = scan_id
            touched[n_touched] = i
            n_touched += 1
    return n_touched


@numba.njit(cache=True, nogil=True, inline="always")
def _walk_family(pa, pb, da, db, bound, rows_along_a, h, w, stamp, scan_id, touched, n):
    """Cells entered through the lines a = k before distance ``bound`` (the JAX mapper's closed
    form: going +a the first line is floor(pa) + 1, going -a floor(pa); through an exact corner
    the cell entered is the diagonal one). ``rows_along_a``: a is y (lines y = k)."""
    if da == 0.0:
        return n  # parallel to this family: no crossing
    forward = da >= 0.0
    step = 1.0 if forward else -1.0
    offset = 0 if forward else -1
    k = math.floor(pa) + (1.0 if forward else 0.0)
    inv = 1.0 / da
    up = db >= 0.0
    while True:
        t = (k - pa) * inv
        if not t < bound:
            return n
        b_at = pb + t * db
        r = int(math.floor(b_at)) if up else int(math.ceil(b_at)) - 1
        c = int(k) + offset
        if rows_along_a:
            r, c = c, r
        # (written out, not a call to _touch: the call made the loop ~6x slower, measured)
        if 0 <= r < h and 0 <= c < w:
            i = r * w + c
            if stamp[i] != scan_id:
                stamp[i] = scan_id
                touched[n] = i
                n += 1
        k += step


@numba.njit(cache=True, nogil=True)
def _insert(log_odds, data, stamp, hit_stamp, touched, scan_id, px, py, dirs, clear_to,
            is_return, any_valid, hit_offset, hit, miss, lo, hi, occupied_at, free_at,
            v_occupied, v_free, v_unknown):
    h, w = log_odds.shape
    flat = log_odds.reshape(-1)
    cells = data.reshape(-1)
    n = 0
    if any_valid:
        n = _touch(int(math.floor(py)), int(math.floor(px)), h, w, stamp, scan_id, touched, n)
    for b in range(dirs.shape[0]):
        bound = clear_to[b] - _END_NUDGE  # crossings strictly before the end, as in JAX
        dx, dy = dirs[b, 0], dirs[b, 1]
        n = _walk_family(px, py, dx, dy, bound, False, h, w, stamp, scan_id, touched, n)
        n = _walk_family(py, px, dy, dx, bound, True, h, w, stamp, scan_id, touched, n)
        if is_return[b]:  # the hit cell: hit_offset (cells) past the return, along the beam
            r = int(math.floor(py + (clear_to[b] + hit_offset) * dy))
            c = int(math.floor(px + (clear_to[b] + hit_offset) * dx))
            if 0 <= r < h and 0 <= c < w:
                n = _touch(r, c, h, w, stamp, scan_id, touched, n)
                hit_stamp[r * w + c] = scan_id
    for j in range(n):
        i = touched[j]
        value = flat[i] + (hit if hit_stamp[i] == scan_id else miss)
        value = min(max(value, lo), hi)
        flat[i] = value
        if value >= occupied_at:
            cells[i] = v_occupied
        elif value <= free_at:
            cells[i] = v_free
        else:
            cells[i] = v_unknown
    return n


class ScanInserter:
    """In-place scan insertion into a map's log-odds (H, W) float32 and its int8 grid (H, W).

    ``ScanInserter(geometry, cfg, angles, range_min, range_max)``; ``insert(log_odds, data,
    sensor_pose, ranges)`` adds one scan taken from ``sensor_pose`` (x, y, theta, world) with
    the beam ``angles`` (B,) of the sensor frame and returns the number of cells it updated.
    ``range_max`` is the sensor's no-return value (such beams clear but do not mark).
    """

    def __init__(self, geometry: GridGeometry, cfg: MapperConfig | None, angles,
                 range_min: float = 0.0, range_max: float = math.inf) -> None:
        self.geometry = geometry
        self.cfg = MapperConfig() if cfg is None else cfg
        self.angles = np.asarray(angles, np.float64)
        self.range_min = float(range_min)
        self.range_max = float(range_max)
        h, w = geometry.shape
        self._stamp = np.zeros(h * w, np.int32)
        self._hit_stamp = np.zeros(h * w, np.int32)
        # A beam enters one cell per grid line it crosses within reach, plus its end cell.
        reach = min(self.cfg.max_range, self.range_max) / float(geometry.resolution)
        per_beam = 2 * (math.ceil(reach) + 2) + 1
        self._touched = np.empty(min(h * w, 1 + len(self.angles) * per_beam), np.int64)
        self._scan_id = 0
        cfg = self.cfg
        self._hit_offset = _END_NUDGE + hit_offset_cells(cfg, float(geometry.resolution))
        f32 = np.float32
        prior = f32(_logit(cfg.prob_prior))
        # The increments in float32, computed as the JAX mapper does (model.hit - model.prior).
        self._hit = f32(f32(_logit(cfg.prob_hit)) - prior)
        self._miss = f32(f32(_logit(cfg.prob_miss)) - prior)
        self._lo, self._hi = f32(_logit(cfg.clamp_min_prob)), f32(_logit(cfg.clamp_max_prob))
        self._occupied_at = _logit(cfg.occupied_prob)
        self._free_at = _logit(cfg.free_prob)

    def insert(self, log_odds: np.ndarray, data: np.ndarray, sensor_pose, ranges) -> int:
        geom = self.geometry
        if log_odds.shape != tuple(geom.shape) or data.shape != tuple(geom.shape):
            raise ValueError(f"ScanInserter.insert: arrays {log_odds.shape} / {data.shape} != "
                             f"geometry shape {tuple(geom.shape)}")
        if log_odds.dtype != np.float32 or data.dtype != np.int8:
            raise ValueError("ScanInserter.insert: log_odds must be float32 and data int8, got "
                             f"{log_odds.dtype} / {data.dtype}")
        ranges = np.asarray(ranges, np.float64)
        if ranges.shape != self.angles.shape:
            raise ValueError(f"ScanInserter.insert: {ranges.shape[0] if ranges.ndim else 0} "
                             f"ranges for {self.angles.shape[0]} beam angles")
        x, y, theta = (float(v) for v in sensor_pose)
        ox, oy, oyaw = geom.origin
        c, s = math.cos(oyaw), math.sin(oyaw)
        res = float(geom.resolution)
        px = (c * (x - ox) + s * (y - oy)) / res
        py = (-s * (x - ox) + c * (y - oy)) / res
        phi = theta - oyaw + self.angles
        dirs = np.stack([np.cos(phi), np.sin(phi)], axis=-1)
        with np.errstate(invalid="ignore"):
            valid = np.isfinite(ranges) & (ranges >= self.range_min)
            max_range = self.cfg.max_range
            is_return = valid & (ranges < min(self.range_max, 1e30)) & (ranges <= max_range)
            clear_to = np.where(valid, np.minimum(ranges, max_range), 0.0) / res
        self._scan_id += 1
        return int(_insert(log_odds, data, self._stamp, self._hit_stamp, self._touched,
                           self._scan_id, px, py, dirs, clear_to, is_return, bool(valid.any()),
                           self._hit_offset, self._hit, self._miss, self._lo, self._hi, self._occupied_at,
                           self._free_at, np.int8(OCCUPIED), np.int8(FREE), np.int8(UNKNOWN)))
