"""Path post-processing: cost-aware shortcuts, gradient smoothing, fixed-spacing resampling.

Geometry here is in continuous grid coordinates ``(row, col)`` in cells, where cell (r, c) spans
[r, r+1) x [c, c+1) and its centre is (r + 0.5, c + 0.5); :mod:`jaxwheel.planning.plan` converts
to and from the world. ``traversal`` is the planner's per-cell cost grid (``np.inf`` = not
allowed). Segments are checked by sampling at most ``step`` cells apart (midpoints of equal
sub-segments), which is also how their traversal cost is integrated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

# The planner's modulo formula, not angles.wrap: plans stay bit for bit (see jaxwheel.angles).
from jaxwheel import numba_cache  # noqa: F401  (kernels cached by source tree)
from jaxwheel.angles import wrap_mod as wrap_angle


@dataclass(frozen=True)
class Path:
    """A planned path in the world.

    ``poses``: (M, 3) float64 (x, y, theta) at uniform arc-length spacing (M >= 2 unless start
    and goal coincide), ending exactly at the goal position (or the free cell it was moved to)
    with the goal heading. ``cost``: the optimal A* cost times the resolution, i.e. the
    traversal-weighted length in metres of the raw cell path (its plain length on cost-1 cells).
    ``cells``: the raw A* (row, col) cells, start to goal. ``start_moved``/``goal_moved``: whether
    the nearest_free policy moved that end off an impassable cell. ``approach_start``: index in
    ``poses`` where the heading-aware final approach (jaxwheel.planning.approach) begins, -1 when
    the path is the plain A* path; from there on the headings are the chair's planned headings
    (reverse segments and in-place rotations possible) and the spacing is at most ``spacing_m``
    rather than uniform. ``approach_note``: what the approach stage did (for logs).
    ``passages``: the (first, last) pose indices of each footprint-aware manoeuvre through a
    narrow passage (jaxwheel.planning.passages), with chair headings likewise; ``passage_note``
    what that stage did.
    """

    poses: np.ndarray
    cost: float
    cells: np.ndarray
    start_moved: bool = False
    goal_moved: bool = False
    approach_start: int = -1
    approach_note: str = ""
    passages: tuple = ()  # (first, last) pose index of each narrow-passage manoeuvre
    passage_note: str = ""

    @property
    def length(self) -> float:
        """Arc length of ``poses`` in metres."""
        return float(np.sum(np.hypot(*np.diff(self.poses[:, :2], axis=0).T)))


@numba.njit(cache=True, nogil=True)
def _segment_cost(traversal, r0, c0, r1, c1, step):  # pragma: no cover - compiled
    """Integral of the traversal cost along a segment (cells); inf if it touches an impassable or
    out-of-grid cell."""
    rows, cols = traversal.shape
    length = math.hypot(r1 - r0, c1 - c0)
    n = max(1, int(math.ceil(length / step)))
    total = 0.0
    for k in range(n):
        t = (k + 0.5) / n
        r = int(math.floor(r0 + t * (r1 - r0)))
        c = int(math.floor(c0 + t * (c1 - c0)))
        if r < 0 or r >= rows or c < 0 or c >= cols:
            return np.inf
        value = traversal[r, c]
        if value == np.inf:
            return np.inf
        total += value
    return total * length / n


@numba.njit(cache=True, nogil=True)
def _polyline_costs(traversal, points, step):  # pragma: no cover - compiled
    out = np.empty(points.shape[0] - 1)
    for i in range(points.shape[0] - 1):
        out[i] = _segment_cost(traversal, points[i, 0], points[i, 1], points[i + 1, 0],
                               points[i + 1, 1], step)
    return out


@numba.njit(cache=True, nogil=True)
def _shortcut_kernel(traversal, points, step, cost_rtol, max_length):  # pragma: no cover
    m = points.shape[0]
    cumulative = np.zeros(m)
    seg = _polyline_costs(traversal, points, step)
    for i in range(m - 1):
        cumulative[i + 1] = cumulative[i] + seg[i]
    keep = np.empty(m, dtype=np.int64)
    keep[0] = 0
    count = 1
    i = 0
    while i < m - 1:
        best = i + 1
        for j in range(i + 2, m):
            if math.hypot(points[j, 0] - points[i, 0], points[j, 1] - points[i, 1]) > max_length:
                break
            direct = _segment_cost(traversal, points[i, 0], points[i, 1], points[j, 0],
                                   points[j, 1], step)
            along = cumulative[j] - cumulative[i]
            if direct <= along * (1.0 + cost_rtol) + 1e-12 * along:
                best = j
        keep[count] = best
        count += 1
        i = best
    return keep[:count]


def shortcut(traversal: np.ndarray, points: np.ndarray, step: float, cost_rtol: float,
             max_length: float) -> np.ndarray:
    """Greedy cost-aware line-of-sight shortcut of a polyline (grid coordinates).

    From each kept vertex, jump to the farthest later vertex (within ``max_length`` cells) whose
    straight segment is passable and costs at most ``1 + cost_rtol`` times the polyline between
    them. Returns the kept vertices (first and last always kept).
    """
    points = np.ascontiguousarray(points, dtype=np.float64)
    if points.shape[0] <= 2:
        return points.copy()
    keep = _shortcut_kernel(np.ascontiguousarray(traversal, dtype=np.float64), points,
                            float(step), float(cost_rtol), float(max_length))
    return points[keep]


@numba.njit(cache=True, nogil=True)
def _smooth_kernel(traversal, anchor, iterations, weight_data, weight_smooth, step):  # pragma: no cover
    points = anchor.copy()
    m = points.shape[0]
    for _ in range(iterations):
        for i in range(1, m - 1):
            r_new = points[i, 0] + weight_data * (anchor[i, 0] - points[i, 0]) + weight_smooth * (
                points[i - 1, 0] + points[i + 1, 0] - 2.0 * points[i, 0])
            c_new = points[i, 1] + weight_data * (anchor[i, 1] - points[i, 1]) + weight_smooth * (
                points[i - 1, 1] + points[i + 1, 1] - 2.0 * points[i, 1])
            # Keep the move only if both adjacent segments stay passable.
            if _segment_cost(traversal, points[i - 1, 0], points[i - 1, 1], r_new, c_new,
                             step) == np.inf:
                continue
            if _segment_cost(traversal, r_new, c_new, points[i + 1, 0], points[i + 1, 1],
                             step) == np.inf:
                continue
            points[i, 0] = r_new
            points[i, 1] = c_new
    return points


def gradient_smooth(traversal: np.ndarray, points: np.ndarray, iterations: int,
                    weight_data: float, weight_smooth: float, step: float) -> np.ndarray:
    """Gauss-Seidel gradient smoothing of a polyline with fixed ends (grid coordinates).

    Each sweep moves every interior point by ``weight_data * (anchor - p) + weight_smooth *
    (prev + next - 2 p)``; a move is rejected if a segment to a neighbour would become impassable,
    so a passable polyline stays passable.
    """
    points = np.ascontiguousarray(points, dtype=np.float64)
    if points.shape[0] <= 2 or iterations == 0:
        return points.copy()
    return _smooth_kernel(np.ascontiguousarray(traversal, dtype=np.float64), points,
                          int(iterations), float(weight_data), float(weight_smooth), float(step))


def resample(points: np.ndarray, spacing: float) -> np.ndarray:
    """Points at uniform arc length along a polyline, first and last vertices included.

    The arc-length step is ``L / ceil(L / spacing)`` <= ``spacing`` so that every step is equal.
    Repeated vertices are dropped. A zero-length polyline gives its single point.
    """
    points = np.asarray(points, dtype=np.float64)
    seg = np.hypot(*np.diff(points, axis=0).T) if points.shape[0] > 1 else np.zeros(0)
    keep = np.concatenate([[True], seg > 0])
    points, seg = points[keep], seg[seg > 0]
    total = float(seg.sum())
    if total == 0.0:
        return points[:1].copy()
    n = max(1, math.ceil(total / spacing - 1e-9))
    s = np.concatenate([[0.0], np.cumsum(seg)])
    targets = np.linspace(0.0, total, n + 1)
    out = np.stack([np.interp(targets, s, points[:, k]) for k in range(points.shape[1])], axis=-1)
    out[-1] = points[-1]
    return out


def headings(xy: np.ndarray, final_heading: float) -> np.ndarray:
    """Tangent headings of a world polyline (central differences), the last one ``final_heading``.

    Returned in (-pi, pi].
    """
    xy = np.asarray(xy, dtype=np.float64)
    m = xy.shape[0]
    theta = np.empty(m)
    if m >= 2:
        ahead = np.concatenate([xy[1:], xy[-1:]])
        behind = np.concatenate([xy[:1], xy[:-1]])
        d = ahead - behind
        theta[:] = np.arctan2(d[:, 1], d[:, 0])
    theta[-1] = final_heading
    return wrap_angle(theta)


def polyline_passable(traversal: np.ndarray, points: np.ndarray, step: float) -> bool:
    """Whether every segment of a polyline (grid coordinates) avoids impassable cells."""
    points = np.ascontiguousarray(points, dtype=np.float64)
    if points.shape[0] < 2:
        return True
    costs = _polyline_costs(np.ascontiguousarray(traversal, dtype=np.float64), points,
                            float(step))
    return bool(np.all(np.isfinite(costs)))


def nearest_pose_index(poses: np.ndarray, xy) -> int:
    """Index of the path pose (M, 3+) nearest to the point ``xy`` (position only)."""
    poses = np.asarray(poses, dtype=float)
    return int(np.argmin(np.hypot(poses[:, 0] - xy[0], poses[:, 1] - xy[1])))


# Poses this close to the nearest one (m) are the same place: an in-place turn's poses.
_SAME_PLACE_M = 1e-3


def progress_index(poses: np.ndarray, pose) -> int:
    """Index of the path pose (M, 3+) where the chair at ``pose`` (x, y, theta) is: the nearest
    by position, and among poses at that same place (an in-place turn repeats the position) the
    one nearest in heading. Position only, the first of them is at least as early as the chair."""
    poses = np.asarray(poses, dtype=float)
    pose = np.asarray(pose, dtype=float).reshape(-1)
    d = np.hypot(poses[:, 0] - pose[0], poses[:, 1] - pose[1])
    same = np.flatnonzero(d <= d.min() + _SAME_PLACE_M)
    if len(pose) < 3 or len(same) == 1:
        return int(same[0])
    turn = np.abs(wrap_angle(poses[same, 2] - pose[2]))
    return int(same[np.argmin(turn)])


def driven_manoeuvre(path: Path, pose) -> str:
    """Which planned manoeuvre the chair at ``pose`` (x, y, theta) is driving: "approach" (the
    final one, to the goal heading), "passage" (through a narrow passage) or "" (neither: on the
    A* path, before a manoeuvre or past a passage). The simulator's replan policy and the
    bridge's ManoeuvreKeeper keep such a path until it is blocked ahead or left (a replan
    starts from another pose and may pick another manoeuvre: the chair would dither)."""
    i = progress_index(path.poses, pose)
    if path.approach_start >= 0 and i >= path.approach_start:
        return "approach"
    if any(a <= i <= b for a, b in path.passages):
        return "passage"
    return ""


def on_manoeuvre(path: Path, pose) -> bool:
    """Whether the chair at ``pose`` (x, y, theta) drives one of the path's planned manoeuvres
    (:func:`driven_manoeuvre`)."""
    return bool(driven_manoeuvre(path, pose))


def has_manoeuvre(path: Path, kind: str) -> bool:
    """Whether ``path`` plans a manoeuvre of that kind ("approach" / "passage")."""
    return path.approach_start >= 0 if kind == "approach" else bool(path.passages)


def blocked_ahead(poses: np.ndarray, xy, sdf_values: np.ndarray, grid, clearance: float,
                  distance: float) -> bool:
    """Whether the next ``distance`` metres of a path (poses (M, 3+)) from the pose nearest to
    ``xy`` pass within ``clearance`` of an obstacle: nearest-cell values of the signed distance
    field ``sdf_values`` of ``grid`` (an OccupancyGrid; points off it are not blocked), with
    half a cell of slack (the simulator's and the bridge's blocked-path replanning)."""
    from jaxwheel.maps.sdf import sdf_lookup

    poses = np.asarray(poses, dtype=float)
    ahead = poses[nearest_pose_index(poses, xy):]
    along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(ahead[:, :2], axis=0).T))])
    clear = sdf_lookup(sdf_values, grid, ahead[along <= distance, :2])
    return bool(np.any(clear < clearance - 0.5 * grid.resolution))
