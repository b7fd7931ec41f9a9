"""Clearance-keeping string pulling of the planned path (``planner.smoothing.string_pull``).

An 8-connected A* path that has to rise across a corridor does it in grid steps: diagonal,
straight, diagonal (a staircase). The chair following it turns left, right, left where one
turn would do (docs/comfort.md: two of paper_corridor's four w reversals). The cost-aware
shortcut (:func:`jaxwheel.planning.path.shortcut`) cannot remove a stair: the straight line
across it leaves the inflation's cost valley, so it costs more.

Here a straight segment replaces a stretch of the raw path when it keeps clearance instead: it
touches no impassable cell, and its smallest distance to an impassable cell (the inscribed
inflation's edge: the footprint's inscribed circle just touches an obstacle there) is at least
the smaller of the stretch's own smallest distance and ``floor`` cells. ``floor = inf``: the
path never comes closer to an obstacle than the A* path did between the same two points;
``floor = 0``: plain line-of-sight string pulling. Greedy: from each kept vertex, the farthest
admissible later vertex within ``max_length`` cells. :func:`pull_open_stretches` applies it to
the smoothed A* path after the narrow-passage search, between its manoeuvres (they stay).

Geometry in continuous grid coordinates (row, col), as :mod:`jaxwheel.planning.path`; segments
are sampled every <= ``step`` cells (midpoints of equal sub-segments) as there.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from scipy.ndimage import distance_transform_edt

from jaxwheel import numba_cache  # noqa: F401  (kernels cached by source tree)
from jaxwheel.planning.path import headings, resample


def clearance_cells(traversal: np.ndarray) -> np.ndarray:
    """Distance (cells) from each cell's centre to the nearest impassable cell's centre; 0 on
    impassable cells, inf when none is."""
    free = np.isfinite(traversal)
    if free.all():
        return np.full(traversal.shape, np.inf)
    return distance_transform_edt(free)


@numba.njit(cache=True, nogil=True)
def _segment_clearance(clearance, r0, c0, r1, c1, step, skip_blocked):  # pragma: no cover
    """Smallest clearance sampled along a segment; 0 if a sample is impassable or off the grid,
    unless ``skip_blocked``: then those samples are skipped (a raw diagonal step between two
    cell centres may graze an impassable corner cell; its clearance is that of the cells it
    joins)."""
    rows, cols = clearance.shape
    n = max(1, int(math.ceil(math.hypot(r1 - r0, c1 - c0) / step)))
    smallest = np.inf
    for k in range(n):
        t = (k + 0.5) / n
        r = int(math.floor(r0 + t * (r1 - r0)))
        c = int(math.floor(c0 + t * (c1 - c0)))
        value = 0.0 if r < 0 or r >= rows or c < 0 or c >= cols else clearance[r, c]
        if value <= 0.0:
            if skip_blocked:
                continue
            return 0.0
        smallest = min(smallest, value)
    return smallest


@numba.njit(cache=True, nogil=True)
def _pull_kernel(clearance, points, step, max_length, floor):  # pragma: no cover - compiled
    m = points.shape[0]
    keep = np.empty(m, dtype=np.int64)
    keep[0] = 0
    count = 1
    i = 0
    while i < m - 1:
        best = i + 1
        stretch = _segment_clearance(clearance, points[i, 0], points[i, 1], points[i + 1, 0],
                                     points[i + 1, 1], step, True)
        for j in range(i + 2, m):
            if math.hypot(points[j, 0] - points[i, 0], points[j, 1] - points[i, 1]) > max_length:
                break
            stretch = min(stretch, _segment_clearance(
                clearance, points[j - 1, 0], points[j - 1, 1], points[j, 0], points[j, 1], step,
                True))
            direct = _segment_clearance(clearance, points[i, 0], points[i, 1], points[j, 0],
                                        points[j, 1], step, False)
            if direct > 0.0 and direct >= min(stretch, floor):
                best = j
        keep[count] = best
        count += 1
        i = best
    return keep[:count]


def string_pull(traversal: np.ndarray, points: np.ndarray, step: float, max_length: float,
                floor: float, clearance: np.ndarray | None = None) -> np.ndarray:
    """The kept vertices of a polyline (grid coordinates; first and last always kept) after
    clearance-keeping line-of-sight shortcuts (module docstring). ``step``: sample spacing of
    the segment checks, ``max_length``: longest segment tried (bounds the work), ``floor``: the
    clearance always allowed, all in cells; ``clearance``: :func:`clearance_cells` of
    ``traversal`` if already at hand.

    Every output segment avoids impassable cells, and its smallest sampled clearance is at least
    min(the smallest along the input vertices it replaces, ``floor``).
    """
    points = np.ascontiguousarray(points, dtype=np.float64)
    if points.shape[0] <= 2:
        return points.copy()
    clearance = clearance_cells(traversal) if clearance is None else clearance
    return points[_pull_kernel(clearance, points, float(step), float(max_length), float(floor))]


def _pull_stretch(geometry, traversal, clearance, poses, cfg) -> np.ndarray:
    """One open stretch of world poses (M, 3), pulled: its end poses kept as they are, between
    them the pulled polyline resampled at ``cfg.spacing_m`` with tangent headings."""
    if len(poses) <= 2:
        return poses
    res = float(geometry.resolution)
    sm = cfg.smoothing
    grid_xy = geometry.world_to_cell_float(poses[:, :2])
    kept = string_pull(traversal, grid_xy, sm.check_step_cells, sm.shortcut_max_length_m / res,
                       sm.string_pull_clearance_m / res, clearance)
    if len(kept) == len(grid_xy):
        return poses
    xy = geometry.cell_to_world(resample(kept, cfg.spacing_m / res) - 0.5)
    xy[0], xy[-1] = poses[0, :2], poses[-1, :2]
    theta = headings(xy, float(poses[-1, 2]))
    theta[0] = poses[0, 2] if theta.size > 1 else theta[0]
    return np.concatenate([xy, theta[:, None]], axis=1)


def pull_open_stretches(geometry, traversal: np.ndarray, poses: np.ndarray, spans, cfg
                        ) -> tuple[np.ndarray, tuple]:
    """The planned poses (M, 3, world) with every stretch outside the narrow-passage manoeuvres
    ``spans`` ((first, last) pose indices, jaxwheel.planning.passages) string-pulled on the
    planner's ``traversal`` grid (``geometry``: its costmap's), and the spans' new indices. The
    manoeuvres and every stretch's end poses are kept as they are. ``cfg``: the PlannerConfig
    (spacing_m; smoothing's check_step_cells, shortcut_max_length_m, string_pull_clearance_m).

    The first stretch's start heading stays the plan's (the tangent of the unpulled path there);
    the reference leaves the chair along the chair's own heading anyway."""
    poses = np.asarray(poses, dtype=np.float64)
    clearance = clearance_cells(traversal)
    bounds = [0, *[i for span in spans for i in span], len(poses) - 1]
    pieces, new_spans, count = [], [], 0
    for k in range(0, len(bounds), 2):
        first, last = bounds[k], bounds[k + 1]
        piece = _pull_stretch(geometry, traversal, clearance, poses[first:last + 1], cfg)
        piece = piece[1:] if k > 0 else piece  # its first pose ends the manoeuvre before
        if k + 2 < len(bounds):  # its last pose starts the next manoeuvre
            piece = piece[:-1]
            span = poses[bounds[k + 1]:bounds[k + 2] + 1]
            pieces += [piece, span]
            new_spans.append((count + len(piece), count + len(piece) + len(span) - 1))
            count += len(piece) + len(span)
        else:
            pieces.append(piece)
    return np.concatenate(pieces), tuple(new_spans)


def segment_clearance(clearance: np.ndarray, a, b, step: float, skip_blocked: bool = False
                      ) -> float:
    """Smallest clearance (cells, of :func:`clearance_cells`) sampled along the segment a-b in
    grid coordinates (0: it touches an impassable or off-grid cell, unless ``skip_blocked``)."""
    return float(_segment_clearance(np.ascontiguousarray(clearance, dtype=np.float64),
                                    float(a[0]), float(a[1]), float(b[0]), float(b[1]),
                                    float(step), bool(skip_blocked)))
