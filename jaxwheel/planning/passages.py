"""Narrow passages on a planned route: the passability verdict and the footprint-aware search.

- :func:`narrowest_passage`: the free width across the route (distance to the lethal cells on
  both sides of each path point, :func:`cross_widths`) at its narrowest point; below the
  footprint's width + 2 ``min_margin_m`` the passage is too narrow for the chair
  (:class:`PassageTooNarrowError`, whose message the user sees);
- :func:`refine_passages`: where the smoothed A* path's poses (tangent headings) come close to
  obstacles with the exact rectangle, the stretch around them is replaced by a Hybrid-A*
  manoeuvre (:func:`jaxwheel.planning.approach.search_manoeuvre`) on the exact rectangle from
  a pose of the path before the passage (or the chair's pose) to one after it: centred,
  aligned with the passage before entry, turning where there is room and reversing where the
  chair cannot turn (Nav2's Smac Hybrid-A* used the same way, only where needed).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import NamedTuple

import numpy as np
from scipy import ndimage

from jaxwheel.maps.grid import LETHAL_OBSTACLE, NO_INFORMATION, Costmap
from jaxwheel.planning.approach import (
    _drop_repeats,
    approach_field,
    direct_link_poses,
    drivable_settings,
    pose_clearance,
    pose_free,
    search_manoeuvre,
)
from jaxwheel.planning.astar import NoPathError
from jaxwheel.planning.config import PlannerConfig
from jaxwheel.planning.path import wrap_angle
from jaxwheel.robot import WheelchairParams, circumscribed_radius


class PassageTooNarrowError(NoPathError):
    """The route needs a passage narrower than the chair plus its margins (the verdict)."""

    def __init__(self, location, clear_width_m: float, required_width_m: float,
                 footprint_width_m: float, min_margin_m: float):
        self.location = (float(location[0]), float(location[1]))
        self.clear_width_m = float(clear_width_m)
        self.required_width_m = float(required_width_m)
        super().__init__(
            f"passage at ({self.location[0]:.2f}, {self.location[1]:.2f}): "
            f"{self.clear_width_m:.2f} m clear, the chair needs {self.required_width_m:.3f} m "
            f"({footprint_width_m:.3f} m wide + 2 x {min_margin_m:.3f} m margin)")


class Bottleneck(NamedTuple):
    """The narrowest point of a route: world position, free width across (m), path index."""

    xy: np.ndarray
    width: float
    index: int


class ObstacleDistance(NamedTuple):
    """Distances from every cell centre to the nearest lethal cell centre (m) and that cell;
    ``unknown`` the cells never observed (None: all observed)."""

    distance: np.ndarray  # (H, W)
    nearest: np.ndarray  # (2, H, W) row, col of the nearest lethal cell
    lethal: np.ndarray  # (H, W) bool
    costmap: Costmap
    unknown: np.ndarray | None = None


def required_width(robot: WheelchairParams, cfg: PlannerConfig) -> float:
    """The narrowest passage the chair may take: its width + 2 ``passages.min_margin_m``."""
    return robot.width + 2.0 * cfg.passages.min_margin_m


def obstacle_distance(costmap: Costmap, allow_unknown: bool = True,
                      unknown: np.ndarray | None = None) -> ObstacleDistance:
    """Euclidean distance transform of the costmap's lethal cells (unknown ones too unless
    ``allow_unknown``), as the planner's obstacles. ``unknown``: (H, W) cells never observed
    (the occupancy grid's -1; the costmap's inflation overwrites them near obstacles)."""
    lethal = costmap.data == LETHAL_OBSTACLE
    if not allow_unknown:
        lethal |= costmap.data == NO_INFORMATION
    res = float(costmap.resolution)
    unknown = None if unknown is None or not np.any(unknown) else np.asarray(unknown, bool)
    if not lethal.any():
        big = np.full(lethal.shape, res * float(sum(lethal.shape)))
        return ObstacleDistance(big, np.full((2, *lethal.shape), -1), lethal, costmap, unknown)
    dist, idx = ndimage.distance_transform_edt(~lethal, sampling=res, return_indices=True)
    return ObstacleDistance(dist, idx, lethal, costmap, unknown)


def _cells(od: ObstacleDistance, xy: np.ndarray) -> np.ndarray:
    return np.floor(od.costmap.geometry.world_to_cell_float(xy)).astype(np.int64)


def _blocked(od: ObstacleDistance, xy: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Whether world points lie in a ``mask`` cell (default: lethal) or off the map."""
    mask = od.lethal if mask is None else mask
    rc = _cells(od, xy)
    h, w = mask.shape
    inside = (rc[..., 0] >= 0) & (rc[..., 0] < h) & (rc[..., 1] >= 0) & (rc[..., 1] < w)
    out = np.ones(rc.shape[:-1], dtype=bool)
    out[inside] = mask[rc[inside][:, 0], rc[inside][:, 1]]
    return out


def cross_widths(od: ObstacleDistance, xy: np.ndarray, probe_m: float) -> np.ndarray:
    """Free width across the passage at world points (N, 2): the distance to the nearest lethal
    cell's square plus the free run in the opposite direction (to the first lethal cell or the
    map's edge, at most ``probe_m``, located to 1/64 cell). Cells never observed
    (``od.unknown``) count as free, so the width is at most the true one; a cross-section with no
    observed free cell has no measured width: inf (a wall seen but for a gap of unobserved cells
    is no door; a door seen free but for a cell at its jamb is at most as wide as measured)."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    geom, res = od.costmap.geometry, float(od.costmap.resolution)
    rc = np.clip(_cells(od, xy), 0, np.array(od.lethal.shape) - 1)
    q = od.nearest[:, rc[:, 0], rc[:, 1]].T  # (N, 2) nearest lethal cell
    if np.any(q < 0):
        return np.full(len(xy), np.inf)
    q_xy = geom.cell_to_world(q)
    away = xy - q_xy
    norm = np.maximum(np.hypot(away[:, 0], away[:, 1]), 1e-9)
    away /= norm[:, None]
    # Distance to the nearest cell's square, in the grid's axes (the map may be rotated).
    local = geom.world_to_cell_float(xy) - (q + 0.5)
    gap = np.maximum(np.abs(local) - 0.5, 0.0)
    near = res * np.hypot(gap[:, 0], gap[:, 1])
    step = 0.25 * res
    t = np.arange(1, int(math.ceil(probe_m / step)) + 1) * step
    hits = _blocked(od, xy[:, None, :] + t[None, :, None] * away[:, None, :])
    first = np.where(hits.any(axis=1), hits.argmax(axis=1), len(t) - 1)
    lo, hi = t[first] - step, t[first]
    for _ in range(4):  # bisect the boundary between the last free and the first blocked sample
        mid = 0.5 * (lo + hi)
        blocked = _blocked(od, xy + mid[:, None] * away)
        hi, lo = np.where(blocked, mid, hi), np.where(blocked, lo, mid)
    width = near + np.where(hits.any(axis=1), 0.5 * (lo + hi), probe_m)
    if od.unknown is not None:
        # The cross-section from the near obstacle's edge to the far one, sampled like the ray.
        s = np.arange(-int(math.ceil(probe_m / step)), len(t) + 1) * step
        inside = (s[None, :] >= -near[:, None]) & (s[None, :] <= t[first][:, None])
        pts = xy[:, None, :] + s[None, :, None] * away[:, None, :]
        seen_free = ~_blocked(od, pts, od.unknown) & ~_blocked(od, pts) & inside
        width = np.where(seen_free.any(axis=1), width, np.inf)
    return width


def narrowest_passage(od: ObstacleDistance, xy: np.ndarray, width_needed: float,
                      probe_m: float, exempt: list[np.ndarray], exempt_radius: float
                      ) -> Bottleneck | None:
    """The narrowest point of the route ``xy`` (N, 2) narrower than ``width_needed``, or None.

    The width across is at least twice a point's clearance, so only points with less than half
    the width needed are measured; points within ``exempt_radius`` of an ``exempt`` position
    (the start, the goal) are not judged, nor cross-sections through cells never observed
    (:func:`cross_widths`)."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    rc = np.clip(_cells(od, xy), 0, np.array(od.lethal.shape) - 1)
    clear = od.distance[rc[:, 0], rc[:, 1]] - 0.5 * float(od.costmap.resolution)
    judged = clear < 0.5 * width_needed
    for p in exempt:
        judged &= np.hypot(*(xy - np.asarray(p)[:2]).T) > exempt_radius
    idx = np.flatnonzero(judged)
    if len(idx) == 0:
        return None
    widths = cross_widths(od, xy[idx], probe_m)
    k = int(np.argmin(widths))
    if widths[k] >= width_needed:
        return None
    return Bottleneck(xy[idx[k]].copy(), float(widths[k]), int(idx[k]))


def widest_route_cells(od: ObstacleDistance, start_cell, goal_cell, exempt: np.ndarray
                       ) -> np.ndarray | None:
    """The cells of the way from ``start_cell`` to ``goal_cell`` (row, col) that keeps farthest
    from the lethal cells: those at least as clear as the largest clearance at which the two
    are still connected (8-neighbours, as the A* moves), plus the ``exempt`` cells (H, W bool:
    around the start and goal, not judged). None: no lethal-free way at all.

    Its narrowest point is the passage that blocks the way (a saddle of the clearance, where
    the nearest lethal cells lie on either side); the shortest way through the inflation can
    instead squeeze through a crevice of a partly mapped wall or along a desk's corner."""
    free = ~od.lethal
    eight = np.ones((3, 3), dtype=bool)
    (r0, c0), (r1, c1) = start_cell, goal_cell

    def allowed(t: float) -> np.ndarray | None:
        cells = free & ((od.distance >= t) | exempt)
        labels, _ = ndimage.label(cells, structure=eight)
        same = labels[r0, c0] != 0 and labels[r0, c0] == labels[r1, c1]
        return cells if same else None

    levels = np.unique(od.distance[free & ~exempt])
    best = allowed(-np.inf)
    lo, hi = 0, len(levels) - 1  # largest level that still connects: bisection
    while best is not None and lo <= hi:
        mid = (lo + hi) // 2
        cells = allowed(float(levels[mid]))
        if cells is None:
            hi = mid - 1
        else:
            best, lo = cells, mid + 1
    return best


def saddle_passage(od: ObstacleDistance, route: np.ndarray, exempt: np.ndarray,
                   width_needed: float, probe_m: float) -> Bottleneck | None:
    """The narrowest passage of a route's cells (K, 2) (row, col) closer than half
    ``width_needed`` to a lethal cell and not ``exempt`` (H, W), measured between the
    obstacles on its two sides: from a cell's nearest lethal square to the nearest lethal
    square beyond the cell (the half-plane away from the first, within ``probe_m``). None: none
    narrower than ``width_needed`` whose cross-section was seen free (as :func:`cross_widths`).

    :func:`cross_widths`' single ray away from the nearest obstacle can pass beside the far
    side's corner: office_gap_01 mapped by the RS-Helios showed of the far desk only the end
    of the wall beside it, and the ray measured 2 m through the 0.45 m gap (no verdict)."""
    res = float(od.costmap.resolution)
    route = np.asarray(route, dtype=np.int64).reshape(-1, 2)
    r, c = route[:, 0], route[:, 1]
    judged = ~od.lethal[r, c] & ~exempt[r, c] & (od.distance[r, c] - 0.5 * res < 0.5 * width_needed)
    cells = route[judged]
    if len(cells) == 0 or not od.lethal.any():
        return None
    reach = int(math.ceil(probe_m / res))
    lo, hi = cells.min(axis=0) - reach, cells.max(axis=0) + reach
    walls = np.argwhere(od.lethal)
    walls = walls[np.all((walls >= lo) & (walls <= hi), axis=1)]
    near = od.nearest[:, cells[:, 0], cells[:, 1]].T  # (n, 2) each cell's nearest lethal cell
    widths = np.full(len(cells), np.inf)
    partner = np.zeros_like(cells)
    for k in range(0, len(cells), 64):  # (64, walls) at a time
        p, q1 = cells[k : k + 64, None, :], near[k : k + 64, None, :]
        to_wall, to_near = walls[None] - p, q1 - p
        beyond = (np.einsum("nki,nki->nk", to_wall, np.broadcast_to(to_near, to_wall.shape)) < 0) \
            & (np.hypot(to_wall[..., 0], to_wall[..., 1]) * res <= probe_m)
        gap = np.maximum(np.abs(walls[None] - q1) - 1, 0)  # cells between the two squares
        gap = np.where(beyond, res * np.hypot(gap[..., 0], gap[..., 1]), np.inf)
        j = np.argmin(gap, axis=1)
        widths[k : k + 64] = gap[np.arange(len(j)), j]
        partner[k : k + 64] = walls[j]
    for i in np.argsort(widths):
        if widths[i] >= width_needed:
            return None
        if _seen_free_between(od, near[i], partner[i]):
            middle = 0.5 * (near[i] + partner[i]).astype(np.float64)  # between the two sides
            return Bottleneck(od.costmap.geometry.cell_to_world(middle), float(widths[i]), -1)
    return None


def _seen_free_between(od: ObstacleDistance, a, b) -> bool:
    """Whether the segment between two cells' centres crosses an observed free cell."""
    t = np.linspace(0.0, 1.0, 4 * int(np.max(np.abs(np.asarray(b) - a))) + 2)
    rc = np.rint(np.asarray(a)[None] + t[:, None] * (np.asarray(b) - a)[None]).astype(np.int64)
    free = ~od.lethal[rc[:, 0], rc[:, 1]]
    if od.unknown is not None:
        free &= ~od.unknown[rc[:, 0], rc[:, 1]]
    return bool(free.any())


def close_passage(traversal: np.ndarray, od: ObstacleDistance, at: Bottleneck,
                  width_needed: float, radius_m: float) -> np.ndarray:
    """The traversal costs with the passage at ``at`` made impassable: the cells within
    ``radius_m`` of it closer than half ``width_needed`` to a lethal cell."""
    geom, res = od.costmap.geometry, float(od.costmap.resolution)
    rows, cols = np.indices(traversal.shape)
    centre = geom.world_to_cell_float(at.xy)
    near = np.hypot(rows + 0.5 - centre[0], cols + 0.5 - centre[1]) * res <= radius_m
    tight = od.distance - 0.5 * res < 0.5 * width_needed
    out = traversal.copy()
    out[near & tight] = np.inf
    return out


# ----------------------------------------------------------------------------- footprint search


class PassageResult(NamedTuple):
    """The path with its narrow stretches replaced: ``poses`` (M, 3), ``spans`` (start, end)
    indices of each manoeuvre in ``poses``, ``reaches_goal`` (the last manoeuvre ends at the
    goal with its heading), ``note`` (what happened, for logs)."""

    poses: np.ndarray
    spans: tuple
    reaches_goal: bool
    note: str


def _arclength(poses: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(poses[:, :2], axis=0).T))])


def _narrow_runs(poses: np.ndarray, od: ObstacleDistance, reach: float, cfg) -> list:
    """Index ranges [a, b] of path poses near enough to obstacles for the heading to matter,
    merged when their windows would overlap."""
    res = float(od.costmap.resolution)
    rc = np.clip(_cells(od, poses[:, :2]), 0, np.array(od.lethal.shape) - 1)
    clear = od.distance[rc[:, 0], rc[:, 1]] - 0.5 * res
    near = np.flatnonzero(clear < reach + cfg.narrow_clearance_m)
    if len(near) == 0:
        return []
    s = _arclength(poses)
    runs = [[int(near[0]), int(near[0])]]
    for i in near[1:]:
        if s[i] - s[runs[-1][1]] <= cfg.window_before_m + cfg.window_after_m:
            runs[-1][1] = int(i)
        else:
            runs.append([int(i), int(i)])
    return runs


def _field(costmap, poses, robot, planner: PlannerConfig, half_extra: float):
    """The exact-rectangle collision field around ``poses`` (a square crop)."""
    lo, hi = poses[:, :2].min(axis=0), poses[:, :2].max(axis=0)
    half = 0.5 * float(np.max(hi - lo)) + half_extra
    field = approach_field(costmap, 0.5 * (lo + hi), half, robot, planner.approach,
                           planner.allow_unknown)
    margin = planner.passages.min_margin_m
    return field._replace(exact=True, required=margin, goal_floor=margin, slope=0.0)


def _search_config(planner: PlannerConfig, robot: WheelchairParams):
    pc = planner.passages
    return replace(drivable_settings(planner.approach, robot), max_expansions=pc.max_expansions,
                   preferred_clearance_m=pc.preferred_clearance_m,
                   clearance_weight=pc.clearance_weight,
                   turn_clearance_weight=pc.turn_clearance_weight,
                   rotation_cost_m_per_rad=pc.rotation_cost_m_per_rad, obstacle_heuristic=True,
                   direct_join=True)


def _window(poses, current, goal, run, od, robot, planner: PlannerConfig, cursor: int):
    """One narrow run's manoeuvre: (head end index k or -1 for the current pose, link +
    manoeuvre poses, root index, reaches goal, note), or None with a note."""
    pc, res = planner.passages, float(od.costmap.resolution)
    reach = circumscribed_radius(robot)
    s = _arclength(poses)
    a, b = run
    probe = _field(od.costmap, poses[a : b + 1], robot, planner, reach + 2 * res)
    tight = np.flatnonzero(pose_clearance(probe, poses[a : b + 1], cap=pc.narrow_clearance_m
                                          + res) < pc.narrow_clearance_m)
    if len(tight) == 0:
        return None, ""
    f0, f1 = a + int(tight[0]), a + int(tight[-1])
    i_lo = max(int(np.searchsorted(s, s[f0] - pc.window_before_m)), cursor)
    i_root = int(np.searchsorted(s, s[f1] + pc.window_after_m))
    last = len(poses) - 1
    window = poses[max(i_lo, 0) : min(i_root, last) + 1]
    field = _field(od.costmap, np.concatenate([window, goal[None]]) if i_root >= last else window,
                   robot, planner, pc.search_margin_m + reach + 2 * res)
    # Root: the first pose from i_root on that is free (the goal, with its heading, at the end).
    root_index, root = last, goal
    for i in range(min(i_root, last), last):
        if pose_free(field, poses[i], pc.min_margin_m) and field_contains(field, poses[i]):
            root_index, root = i, poses[i]
            break
    reaches_goal = root_index == last
    if reaches_goal:
        c_goal = float(pose_clearance(field, goal, cap=pc.min_margin_m + res))
        field = field._replace(goal_xy=field.to_local(goal)[0][:2].copy(),
                               goal_floor=min(pc.min_margin_m, c_goal),
                               slope=float(planner.approach.goal_clearance_slope))
    # Join targets: free path poses before the passage, thinned to the lattice; the chair.
    idx = np.arange(i_lo, f0)
    stride = max(1, int(round(planner.approach.xy_resolution_m / planner.spacing_m)))
    idx = idx[::stride]
    if len(idx):
        idx = idx[pose_free(field, poses[idx], pc.min_margin_m)]
    targets, costs, kinds = poses[idx], s[idx] - s[i_lo], list(idx)
    if i_lo == 0 and cursor == 0 and pose_free(field, current, pc.min_margin_m):
        # A path pose is reached along the A* path, which starts at the chair's position with
        # its own tangent: the chair first turns to that tangent, at the in-place turn's cost.
        # Free, the search joined a path pose at the chair's feet and left the controller a
        # turn it drove off the plan to make (office_gap_06: 55 degrees; it stalled there).
        turn = abs(float(wrap_angle(poses[0, 2] - current[2])))
        costs = costs + pc.rotation_cost_m_per_rad * turn
        targets = np.concatenate([targets, current[None]])
        costs = np.concatenate([costs, [0.0]])
        kinds.append(-1)
    if len(kinds) == 0:
        return None, f"passage near ({poses[f0, 0]:.2f}, {poses[f0, 1]:.2f}): no free pose " \
                     "before it"
    manoeuvre, tgt, expansions, status = search_manoeuvre(
        field, _search_config(planner, robot), root, targets, costs, planner.spacing_m)
    where = f"({poses[f0, 0]:.2f}, {poses[f0, 1]:.2f})"
    if manoeuvre is None:
        why = "budget max_expansions exhausted" if status == 0 else "no collision-free manoeuvre"
        return None, f"passage near {where}: footprint search failed ({why}, {expansions} " \
                     "expansions); the A* path is kept"
    link = direct_link_poses(targets[tgt], manoeuvre[0], planner.spacing_m)
    # Without repeated poses (the target ends the head, the link ends at the manoeuvre's start).
    piece = _drop_repeats(np.concatenate([targets[tgt][None], link, manoeuvre]))[1:]
    return (int(kinds[tgt]), piece, root_index, reaches_goal), \
        f"passage near {where}: footprint search ({expansions} expansions)"


def field_contains(field, pose) -> bool:
    """Whether a world pose lies inside the field's crop (with the footprint's reach)."""
    local = field.to_local(np.asarray(pose, dtype=np.float64))[0]
    h, w = field.occupied.shape
    r = field.reach
    return bool(r <= local[0] <= w * field.resolution - r and r <= local[1] <= h *
                field.resolution - r)


def refine_passages(costmap: Costmap, od: ObstacleDistance, poses: np.ndarray, current,
                    goal, robot: WheelchairParams, planner: PlannerConfig) -> PassageResult:
    """Replace the narrow stretches of an A* path (tangent headings) by footprint-aware
    manoeuvres (see the module docstring); stretches whose search fails stay as they were."""
    poses = np.asarray(poses, dtype=np.float64)
    current = np.asarray(current, dtype=np.float64).reshape(3)
    goal = np.array([poses[-1, 0], poses[-1, 1], float(wrap_angle(np.asarray(goal)[2]))])
    runs = _narrow_runs(poses, od, circumscribed_radius(robot), planner.passages)
    out, spans, notes, cursor, reaches_goal = [], [], [], 0, False
    n_out = 0
    for run in runs:
        if run[1] < cursor:
            continue
        found, note = _window(poses, current, goal, run, od, robot, planner, cursor)
        if note:
            notes.append(note)
        if found is None:
            continue
        k, piece, root_index, reaches_goal = found
        head = current[None] if k < 0 else poses[cursor : k + 1]
        out += [head, piece]
        spans.append((n_out + len(head), n_out + len(head) + len(piece) - 1))
        n_out += len(head) + len(piece)
        cursor = root_index + 1
        if reaches_goal:
            break
    if not spans:
        return PassageResult(poses, (), False, "; ".join(notes))
    if cursor <= len(poses) - 1:
        out.append(poses[cursor:])
    merged = np.concatenate(out)
    merged[:, 2] = wrap_angle(merged[:, 2])
    return PassageResult(merged, tuple(spans), reaches_goal, "; ".join(notes))


__all__ = [
    "Bottleneck", "ObstacleDistance", "PassageResult", "PassageTooNarrowError", "close_passage",
    "cross_widths", "narrowest_passage", "obstacle_distance",
    "refine_passages", "required_width", "saddle_passage", "widest_route_cells",
]
