"""Scan insertion into a log-odds map in place, compiled with numba: the simulator's mapper.

Same sensor model and cell rules as :func:`jaxwheel.maps.mapper.mapper_update` (the JAX mapper,
pure and jit-able): per scan each cell is updated at most once, the cell a return lands in once
pushed ``hit_offset_m`` into its surface (:mod:`jaxwheel.maps.surface`) is a hit, every other
cell a beam enters before its measured range (and the sensor's own cell) a miss; a cell that is
both counts as a hit, unless the push moved the hit there from another cell. Beams cross lines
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

from jaxwheel import numba_cache  # noqa: F401  (kernels cached by source tree)
from jaxwheel.maps.config import MapperConfig, hit_offset_cells
from jaxwheel.maps.grid import FREE, OCCUPIED, UNKNOWN, GridGeometry

# Nudge (cells) past a return's end point, as in the JAX mapper: exact ranges end on a face.
_END_NUDGE = 1e-3


def _logit(p: float) -> float:
    return math.log(p / (1.0 - p))


@numba.njit(cache=True, nogil=True, inline="always")
def _touch(r, c, h, w, stamp, scan_id, touched, n_touched, counts, kind):
    """Count one beam passing (kind 0), hitting (1) or pushed-hitting (2) cell (r, c); a cell's
    first touch in this scan lists it and zeroes its counts. Returns the number listed."""
    if 0 <= r < h and 0 <= c < w:
        i = r * w + c
        if stamp[i] != scan_id:
            stamp[i] = scan_id
            touched[n_touched] = i
            n_touched += 1
            counts[i, 0] = 0
            counts[i, 1] = 0
            counts[i, 2] = 0
        counts[i, kind] += 1
    return n_touched


@numba.njit(cache=True, nogil=True, inline="always")
def _walk_family(pa, pb, da, db, bound, rows_along_a, h, w, stamp, scan_id, touched, n, counts):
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
                counts[i, 0] = 0
                counts[i, 1] = 0
                counts[i, 2] = 0
            counts[i, 0] += 1
        k += step


@numba.njit(cache=True, nogil=True)
def push_directions_njit(points, dirs, is_return, k, max_gap):
    """:func:`jaxwheel.maps.surface.push_directions` as a loop (numpy's took ~0.5 ms a scan)."""
    n_beams = points.shape[0]
    out = np.empty((n_beams, 2))
    for b in range(n_beams):
        ends = np.empty((2, 2))
        for side in range(2):
            j = min(max(b + (k if side == 0 else -k), 0), n_beams - 1)
            ddx, ddy = points[j, 0] - points[b, 0], points[j, 1] - points[b, 1]
            usable = is_return[j] and j != b and math.sqrt(ddx * ddx + ddy * ddy) <= max_gap
            ends[side, 0] = points[j, 0] if usable else points[b, 0]
            ends[side, 1] = points[j, 1] if usable else points[b, 1]
        nx, ny = -(ends[0, 1] - ends[1, 1]), ends[0, 0] - ends[1, 0]
        length = math.sqrt(nx * nx + ny * ny)
        if length > 1e-6:
            nx, ny = nx / length, ny / length
            if nx * dirs[b, 0] + ny * dirs[b, 1] < 0.0:  # into the surface: away from the sensor
                nx, ny = -nx, -ny
            out[b, 0], out[b, 1] = nx, ny
        else:
            out[b, 0], out[b, 1] = dirs[b, 0], dirs[b, 1]
    return out


@numba.njit(cache=True, nogil=True)
def _insert(log_odds, data, stamp, counts, touched, scan_id, px, py, dirs, clear_to,
            is_return, any_valid, push, hit, miss, lo, hi, occupied_at, free_at,
            v_occupied, v_free, v_unknown):
    h, w = log_odds.shape
    flat = log_odds.reshape(-1)
    cells = data.reshape(-1)
    n = 0
    if any_valid:
        n = _touch(int(math.floor(py)), int(math.floor(px)), h, w, stamp, scan_id, touched, n,
                   counts, 0)
    for b in range(dirs.shape[0]):
        bound = clear_to[b] - _END_NUDGE  # crossings strictly before the end, as in JAX
        dx, dy = dirs[b, 0], dirs[b, 1]
        n = _walk_family(px, py, dx, dy, bound, False, h, w, stamp, scan_id, touched, n, counts)
        n = _walk_family(py, px, dy, dx, bound, True, h, w, stamp, scan_id, touched, n, counts)
        if is_return[b]:  # the hit cell: the return pushed by ``push`` (cells) into the surface
            end_y = py + (clear_to[b] + _END_NUDGE) * dy
            end_x = px + (clear_to[b] + _END_NUDGE) * dx
            r0, c0 = int(math.floor(end_y)), int(math.floor(end_x))
            r = int(math.floor(end_y + push[b, 1]))
            c = int(math.floor(end_x + push[b, 0]))
            n = _touch(r, c, h, w, stamp, scan_id, touched, n, counts,
                       1 if (r == r0 and c == c0) else 2)
    for j in range(n):
        i = touched[j]
        # A return's own cell wins over passes; a hit the offset pushed into another cell only
        # if no beam of this scan passed that cell (see MapperConfig.hit_offset_m).
        is_hit = counts[i, 1] > 0 or (counts[i, 2] > 0 and counts[i, 0] == 0)
        value = flat[i] + (hit if is_hit else miss)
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
        self._counts = np.zeros((h * w, 3), np.int32)  # this scan's passes, hits, pushed hits
        # A beam enters one cell per grid line it crosses within reach, plus its end cell.
        reach = min(self.cfg.max_range, self.range_max) / float(geometry.resolution)
        per_beam = 2 * (math.ceil(reach) + 2) + 1
        self._touched = np.empty(min(h * w, 1 + len(self.angles) * per_beam), np.int64)
        self._scan_id = 0
        cfg = self.cfg
        self._hit_offset = hit_offset_cells(cfg, float(geometry.resolution))
        self._normal_gap = cfg.normal_max_gap_m / float(geometry.resolution)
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
        push = dirs
        if self.cfg.normal_beams > 0:
            points = np.empty_like(dirs)  # the returns, in cells
            points[:, 0] = px + clear_to * dirs[:, 0]
            points[:, 1] = py + clear_to * dirs[:, 1]
            push = push_directions_njit(points, dirs, is_return, self.cfg.normal_beams,
                                        self._normal_gap)
        self._scan_id += 1
        return int(_insert(log_odds, data, self._stamp, self._counts, self._touched,
                           self._scan_id, px, py, dirs, clear_to, is_return, bool(valid.any()),
                           np.ascontiguousarray(push * self._hit_offset), self._hit, self._miss,
                           self._lo, self._hi, self._occupied_at, self._free_at,
                           np.int8(OCCUPIED), np.int8(FREE), np.int8(UNKNOWN)))
