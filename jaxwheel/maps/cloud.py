"""A 3-D LiDAR cloud to the 2-D grid, as the paper's pipeline does (issue 20 item 3).

Per frame (points (N, 3) in the LiDAR frame, NaN rows = no return):

1. NaN rows are dropped;
2. ground removal: points below ``floor_margin`` above the floor plane (base_link z = 0, the
   chair stands on it) are floor;
3. the height band: points up to ``max_obstacle_height`` (above the chair: it passes under) are
   obstacles, so an overhang inside the band (a table top, a shelf) counts as well as a kerb;
4. the self-filter: points inside the chair's body sections, padded by ``self_filter_margin``,
   are the chair's own;
5. the rest are flattened to a 360-deg scan: per bin the nearest obstacle point's horizontal
   distance (as pointcloud_to_laserscan); a bin without one clears to its farthest other
   return (floor, ceiling: range_max when that is beyond it); a bin with no return at all, or
   only the chair's own (behind its back), is NaN, which the mapper skips, so the chair's
   shadow does not clear the map behind it. The existing log-odds mapper
   (jaxwheel.maps.scan_insertion / mapper) takes that scan at the sensor's pose.

:class:`CloudToGrid` holds the static numbers; :meth:`CloudToGrid.obstacle_mask` and
:meth:`CloudToGrid.scan` are the two steps (numba, ~1 ms for a 57,600-point frame).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from jaxwheel import numba_cache  # noqa: F401  (kernels cached by source tree)

# Point classes of :meth:`CloudToGrid.classify`.
NO_RETURN, SEEN, OBSTACLE = 0, 1, 2  # NaN or the chair's own; floor/ceiling/above the band; band


@numba.njit(cache=True, nogil=True)
def _classify(points, to_base, floor_margin, max_height, boxes, out):
    """Per point: NO_RETURN (NaN, or inside the padded body boxes (S, 6): x0, x1, y0, y1, z0, z1
    in base_link), OBSTACLE (in the band) or SEEN (floor, above the band)."""
    for i in range(points.shape[0]):
        px, py, pz = points[i, 0], points[i, 1], points[i, 2]
        out[i] = NO_RETURN
        if not (math.isfinite(px) and math.isfinite(py) and math.isfinite(pz)):
            continue
        bx = to_base[0, 0] * px + to_base[0, 1] * py + to_base[0, 2] * pz + to_base[0, 3]
        by = to_base[1, 0] * px + to_base[1, 1] * py + to_base[1, 2] * pz + to_base[1, 3]
        bz = to_base[2, 0] * px + to_base[2, 1] * py + to_base[2, 2] * pz + to_base[2, 3]
        own = False
        for b in range(boxes.shape[0]):
            if (boxes[b, 0] <= bx <= boxes[b, 1] and boxes[b, 2] <= by <= boxes[b, 3]
                    and boxes[b, 4] <= bz <= boxes[b, 5]):
                own = True
        if not own:
            out[i] = OBSTACLE if floor_margin <= bz <= max_height else SEEN
    return out


@numba.njit(cache=True, nogil=True, inline="always")
def _bin_of(points, i, bins, n_beams, angle_min, inc):
    """Point i's azimuth bin: ``bins[i]`` when given, else from its atan2."""
    if bins.shape[0] == points.shape[0]:
        return bins[i]
    a = math.atan2(points[i, 1], points[i, 0]) - angle_min + 0.5 * inc
    a = a - 2.0 * math.pi * math.floor(a / (2.0 * math.pi))
    return min(int(a / inc), n_beams - 1)


@numba.njit(cache=True, nogil=True)
def _flatten(points, kind, bins, n_beams, angle_min, range_min, range_max, cluster, out):
    """Per azimuth bin (bin i centred on angle_min + i inc): the nearest OBSTACLE point's
    horizontal distance; without one, the farthest SEEN point's (the beam clears to there;
    range_max and beyond: a no-return beam); without either, NaN (no information: the bin is
    hidden by the chair or has no return, and must not clear what it did not see). ``bins``:
    each point's bin if known (a sensor's fixed azimuths; saves the atan2), else empty.
    The obstacle distance is the mean of the bin's obstacle points within ``cluster`` of the
    nearest: the nearest of many noisy points alone lies ~2 sigma short of the surface."""
    inc = 2.0 * math.pi / n_beams
    far = np.full(n_beams, -1.0)
    out[:] = np.inf
    for i in range(points.shape[0]):
        if kind[i] == NO_RETURN:
            continue
        r = math.hypot(points[i, 0], points[i, 1])
        if r < range_min:
            continue
        b = _bin_of(points, i, bins, n_beams, angle_min, inc)
        if kind[i] == OBSTACLE:
            out[b] = min(out[b], r)
        else:
            far[b] = max(far[b], r)
    if cluster > 0.0:
        total, count = np.zeros(n_beams), np.zeros(n_beams)
        for i in range(points.shape[0]):
            if kind[i] != OBSTACLE:
                continue
            r = math.hypot(points[i, 0], points[i, 1])
            b = _bin_of(points, i, bins, n_beams, angle_min, inc)
            if r >= range_min and r <= out[b] + cluster:
                total[b] += r
                count[b] += 1.0
        for b in range(n_beams):
            if count[b] > 0.0:
                out[b] = total[b] / count[b]
    for b in range(n_beams):
        if out[b] < range_max:
            continue  # an obstacle
        if far[b] < 0.0:
            out[b] = np.nan  # nothing seen
        else:
            out[b] = min(max(far[b], range_min), range_max)
    return out


class CloudToGrid:
    """Cloud (LiDAR frame) -> the mapper's scan: ground removal, height band, self-filter,
    flattening to ``n_beams`` bins from ``angle_min`` (the planar scan's beams, so the mapper,
    the people tracker and the scan log stay as they are)."""

    def __init__(self, lidar_to_base: np.ndarray, sections, half_width: float, *,
                 floor_margin: float, max_height: float, self_filter_margin: float,
                 n_beams: int, angle_min: float, range_min: float, range_max: float,
                 cluster_m: float = 0.0):
        self.to_base = np.asarray(lidar_to_base, np.float64)
        m = float(self_filter_margin)
        self.self_boxes = np.asarray(
            [(s.x_min - m, s.x_max + m, -half_width - m, half_width + m, -np.inf, s.z_max + m)
             for s in sections], np.float64).reshape(-1, 6)
        self.floor_margin, self.max_height = float(floor_margin), float(max_height)
        self.n_beams, self.angle_min = int(n_beams), float(angle_min)
        self.range_min, self.range_max = float(range_min), float(range_max)
        self.cluster_m = float(cluster_m)

    def classify(self, points: np.ndarray) -> np.ndarray:
        """(N,) int8: NO_RETURN (NaN or the chair's own), SEEN (floor, ceiling, above the
        band) or OBSTACLE (in the band) per point."""
        pts = np.asarray(points, np.float32).reshape(-1, 3)
        out = np.empty(len(pts), np.int8)
        return _classify(pts, self.to_base, self.floor_margin, self.max_height, self.self_boxes,
                         out)

    def obstacle_mask(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: the points that mark obstacles (finite, in the band, not the chair)."""
        return self.classify(points) == OBSTACLE

    def bins_of(self, azimuths: np.ndarray) -> np.ndarray:
        """(N,) int32 bin of each azimuth (rad, LiDAR frame), for :meth:`scan`'s ``bins``."""
        inc = 2 * math.pi / self.n_beams
        a = np.mod(np.asarray(azimuths, float) - self.angle_min + 0.5 * inc, 2 * math.pi)
        return np.minimum((a / inc).astype(np.int32), self.n_beams - 1)

    def scan(self, points: np.ndarray, bins: np.ndarray | None = None) -> np.ndarray:
        """(n_beams,) float32 ranges for the log-odds mapper: the nearest obstacle point per bin,
        else the farthest other return (clears to it; >= range_max: range_max, a no-return
        beam), else NaN (the mapper skips it: hidden by the chair or no return at all).
        ``bins``: each point's bin when the sensor's azimuths are fixed (:meth:`bins_of`)."""
        pts = np.asarray(points, np.float32).reshape(-1, 3)
        out = np.empty(self.n_beams, np.float32)
        bins = np.empty(0, np.int32) if bins is None else np.asarray(bins, np.int32)
        return _flatten(pts, self.classify(pts), bins, self.n_beams, self.angle_min,
                        self.range_min, self.range_max, self.cluster_m, out)


def cloud_to_grid(sim, robot, sections) -> CloudToGrid:
    """The :class:`CloudToGrid` of ``sim.lidar`` for ``robot`` (body ``sections``)."""
    from jaxwheel.sim.helios import lidar_to_base_transform

    lidar = sim.lidar
    return CloudToGrid(lidar_to_base_transform(robot), sections, float(robot.footprint_half_width),
                       floor_margin=lidar.floor_margin, max_height=lidar.max_obstacle_height,
                       self_filter_margin=lidar.self_filter_margin, n_beams=lidar.n_beams,
                       angle_min=math.radians(lidar.angle_min_deg), range_min=lidar.range_min,
                       range_max=lidar.range_max, cluster_m=lidar.cloud_cluster_m)
