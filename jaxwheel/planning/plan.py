"""World-coordinate global planning on a Nav2 costmap: poses in, a smoothed resampled Path out."""

from __future__ import annotations

import math

import numpy as np

from jaxwheel.maps.grid import (
    INSCRIBED_INFLATED_OBSTACLE,
    LETHAL_OBSTACLE,
    MAX_NON_OBSTACLE,
    NO_INFORMATION,
    Costmap,
)
from jaxwheel.planning.approach import plan_approach
from jaxwheel.planning.astar import NoPathError, PlannerInputError, astar
from jaxwheel.planning.config import PlannerConfig
from jaxwheel.planning.passages import (
    PassageTooNarrowError,
    close_passage,
    narrowest_passage,
    obstacle_distance,
    refine_passages,
    required_width,
    saddle_passage,
    widest_route_cells,
)
from jaxwheel.planning.path import (
    Path,
    gradient_smooth,
    headings,
    polyline_passable,
    resample,
    shortcut,
    wrap_angle,
)
from jaxwheel.planning.string_pull import pull_open_stretches
from jaxwheel.robot import WheelchairParams, circumscribed_radius

_COST_NAMES = {
    INSCRIBED_INFLATED_OBSTACLE: "inscribed",
    LETHAL_OBSTACLE: "lethal",
    NO_INFORMATION: "unknown",
}


def traversal_costs(data: np.ndarray, cfg: PlannerConfig) -> np.ndarray:
    """Per-cell traversal costs (float64, ``np.inf`` = impassable) of Nav2 costmap values.

    ``1 + cost_weight * c / 252`` for c <= 252; inf for inscribed/lethal; unknown (255) as free
    (cost 1) when ``cfg.allow_unknown``, else inf.
    """
    table = np.empty(256, dtype=np.float64)
    table[: MAX_NON_OBSTACLE + 1] = 1.0 + cfg.cost_weight * (
        np.arange(MAX_NON_OBSTACLE + 1) / MAX_NON_OBSTACLE)
    table[INSCRIBED_INFLATED_OBSTACLE] = np.inf
    table[LETHAL_OBSTACLE] = np.inf
    table[NO_INFORMATION] = 1.0 if cfg.allow_unknown else np.inf
    return table[np.asarray(data, dtype=np.uint8)]


def _as_pose(pose, name: str) -> np.ndarray:
    arr = np.asarray(pose, dtype=np.float64).reshape(-1)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise PlannerInputError(f"{name}: expected a finite (x, y, theta) pose, got {pose!r}")
    return arr


def _fmt_pose(pose: np.ndarray) -> str:
    return f"({pose[0]:.3f}, {pose[1]:.3f}, {pose[2]:.3f})"


def _resolve_endpoint(
    costmap: Costmap, traversal: np.ndarray, pose: np.ndarray, name: str, cfg: PlannerConfig
) -> tuple[tuple[int, int], np.ndarray, bool]:
    """Cell, grid-coordinate point and whether it was moved, for a start or goal pose."""
    geom = costmap.geometry
    point = geom.world_to_cell_float(pose[:2])
    cell = np.floor(point).astype(np.int64)
    rows, cols = traversal.shape
    if not geom.in_bounds(cell):
        raise NoPathError(
            f"{name} pose {_fmt_pose(pose)} is outside the costmap (cell ({cell[0]}, {cell[1]}) of a "
            f"{rows}x{cols} grid, extent x/y {tuple(round(v, 3) for v in geom.extent)})")
    r, c = int(cell[0]), int(cell[1])
    if np.isfinite(traversal[r, c]):
        return (r, c), point, False
    value = int(costmap.data[r, c])
    what = f"{name} pose {_fmt_pose(pose)} lies on an impassable cell ({r}, {c}) (costmap value " \
           f"{value}, {_COST_NAMES.get(value, 'impassable')})"
    if cfg.start_goal_policy == "error":
        raise NoPathError(f"{what}; planner.start_goal_policy='nearest_free' would move it to "
                          "the nearest passable cell")
    radius = cfg.nearest_free_radius_m / geom.resolution
    reach = int(math.ceil(radius)) + 1
    r0, r1 = max(0, r - reach), min(rows, r + reach + 1)
    c0, c1 = max(0, c - reach), min(cols, c + reach + 1)
    rr, cc = np.mgrid[r0:r1, c0:c1]
    dist = np.hypot(rr + 0.5 - point[0], cc + 0.5 - point[1])
    candidates = np.isfinite(traversal[r0:r1, c0:c1]) & (dist <= radius)
    if not candidates.any():
        raise NoPathError(f"{what}, and no passable cell lies within nearest_free_radius_m = "
                          f"{cfg.nearest_free_radius_m} m")
    dist = np.where(candidates, dist, np.inf)
    k = int(np.argmin(dist))  # row-major first among equals: deterministic
    moved = (int(rr.flat[k]), int(cc.flat[k]))
    return moved, np.array([moved[0] + 0.5, moved[1] + 0.5]), True


def plan(
    costmap: Costmap,
    start_pose,
    goal_pose,
    cfg: PlannerConfig | None = None,
    robot: WheelchairParams | None = None,
    approach_committed: bool = False,
    unknown: np.ndarray | None = None,
) -> Path:
    """Optimal A* path between two world poses on a Nav2 costmap, smoothed and resampled.

    Args:
        costmap: Nav2 costs (uint8) with their grid geometry.
        start_pose, goal_pose: (x, y, theta) in the costmap's frame.
        cfg: planner settings (cost conversion, start/goal policy, smoothing, spacing).
        robot: the footprint; given (and ``cfg.approach.enabled``), the heading-aware final
            approach (:func:`jaxwheel.planning.approach.plan_approach`) replaces the end of the
            path when turning in place at the goal is not collision-free (``approach_start``).
        approach_committed: the chair is driving such an approach already: continue it without
            the turn-in-place test (the navigation loop passes this on replans).
        unknown: (H, W) bool, the costmap's cells never observed (a mapped grid's -1): no
            passability verdict is given near them (jaxwheel.planning.passages).

    Returns:
        A :class:`~jaxwheel.planning.path.Path` from the start position (or the free cell it was
        moved to) to the goal position (likewise) at uniform spacing <= ``cfg.spacing_m``, headings
        along the tangent and the goal heading at the end. The first of (smoothed, shortcut only,
        raw cells) whose resampled segments avoid impassable cells (sampled every
        ``smoothing.check_step_cells``) is returned; the raw cells' resampling is the last resort
        and can, in principle, cut the corner of an impassable cell next to a diagonal move.
        Shortcuts never raise the polyline's traversal cost (see PathSmoothingConfig).

    Raises:
        NoPathError: no path, or a start/goal outside the map, or on an impassable cell under the
            ``error`` policy (or with no passable cell within the radius).
        PassageTooNarrowError: (a NoPathError; with ``robot`` and ``cfg.passages.enabled``) the
            only way needs a passage narrower than the footprint + 2 ``min_margin_m``.
        PlannerInputError: malformed poses.
    """
    cfg = PlannerConfig() if cfg is None else cfg
    start = _as_pose(start_pose, "start_pose")
    goal = _as_pose(goal_pose, "goal_pose")
    traversal = traversal_costs(costmap.data, cfg)
    start_cell, start_point, start_moved = _resolve_endpoint(costmap, traversal, start, "start", cfg)
    goal_cell, goal_point, goal_moved = _resolve_endpoint(costmap, traversal, goal, "goal", cfg)
    judge = robot is not None and cfg.passages.enabled
    od = obstacle_distance(costmap, cfg.allow_unknown, unknown) if judge else None
    first_neck = None
    for _ in range(cfg.passages.max_reroutes + 1 if judge else 1):
        try:
            cells, cost = _astar_cells(costmap, traversal, start_cell, goal_cell, cfg)
        except NoPathError as exc:
            neck = first_neck or (_blocked_neck(costmap, od, start_cell, goal_cell, start, goal,
                                                robot, cfg) if judge else None)
            if neck is not None:
                raise _verdict(neck, robot, cfg) from None
            raise NoPathError(f"no path from start pose {_fmt_pose(start)} to goal pose "
                              f"{_fmt_pose(goal)}: {exc}") from None
        poses = _smoothed_poses(costmap, traversal, cells, start_point, goal_point, start, goal,
                                start_moved, goal_moved, cfg)
        if not judge:
            break
        neck = _neck(od, poses[:, :2], start, goal, robot, cfg)
        if neck is None:
            break
        # Too narrow for the chair: close it and look for another way.
        first_neck = first_neck or neck
        traversal = close_passage(traversal, od, neck, required_width(robot, cfg),
                                  circumscribed_radius(robot))
    else:
        raise _verdict(first_neck, robot, cfg)
    approach_start, note, spans, passage_note = -1, "", (), ""
    first_join = 0
    if judge:
        found = refine_passages(costmap, od, poses, start, goal, robot, cfg)
        poses, spans, passage_note = found.poses, found.spans, found.note
    if cfg.smoothing.string_pull:  # the stretches between the narrow-passage manoeuvres
        poses, spans = pull_open_stretches(costmap.geometry, traversal, poses, spans, cfg)
    if judge:
        if spans:
            first_join = spans[-1][1]
        if found.reaches_goal:
            approach_start = spans[-1][0]
            note = f"heading-aware approach by the narrow-passage search ({found.note})"
    if robot is not None and cfg.approach.enabled and approach_start < 0:
        result = plan_approach(costmap, poses, start, goal, robot, cfg.approach, cfg.spacing_m,
                               cfg.allow_unknown, committed=approach_committed,
                               first_join_index=first_join)
        note = result.note
        if result.poses is not None:
            poses, approach_start = result.poses, result.start_index
    return Path(poses=poses, cost=float(cost) * float(costmap.resolution), cells=cells,
                start_moved=start_moved, goal_moved=goal_moved, approach_start=approach_start,
                approach_note=note, passages=spans, passage_note=passage_note)


def _astar_cells(costmap: Costmap, traversal: np.ndarray, start_cell, goal_cell,
                 cfg: PlannerConfig):
    """The optimal A* cells and cost on ``traversal``."""
    # Smallest traversal cost from the uint8 data (8x less memory to scan than the floats).
    smallest = float(traversal_costs(np.min(costmap.data, keepdims=True), cfg)[0, 0])
    if cfg.allow_unknown:
        smallest = min(smallest, 1.0)
    return astar(traversal, start_cell, goal_cell, cfg.heuristic, min_cost=smallest)


def _smoothed_poses(costmap: Costmap, traversal: np.ndarray, cells, start_point, goal_point,
                    start, goal, start_moved: bool, goal_moved: bool, cfg: PlannerConfig):
    """The A* cells shortcut, smoothed and resampled: world poses with tangent headings."""
    # Raw polyline in grid coordinates: the actual start/goal positions and the cell centres between.
    raw = np.concatenate([start_point[None], cells[1:-1] + 0.5, goal_point[None]], axis=0)
    res = float(costmap.resolution)
    sm = cfg.smoothing
    step = sm.check_step_cells
    spacing = cfg.spacing_m / res
    corners = raw
    if sm.shortcut:
        corners = shortcut(traversal, raw, step, sm.shortcut_cost_rtol, sm.shortcut_max_length_m / res)
    candidates = []
    if sm.iterations > 0:
        dense = resample(corners, min(spacing, 1.0))
        smooth = gradient_smooth(traversal, dense, sm.iterations, sm.weight_data, sm.weight_smooth,
                                 step)
        candidates.append(resample(smooth, spacing))
    candidates += [resample(corners, spacing), resample(raw, spacing)]
    # Resampled chords can cut a polyline's corners; take the first candidate that stays passable.
    final = next((p for p in candidates if polyline_passable(traversal, p, step)), candidates[-1])

    xy = costmap.geometry.cell_to_world(final - 0.5)
    if start_moved is False:
        xy[0] = start[:2]
    if goal_moved is False:
        xy[-1] = goal[:2]
    theta = headings(xy, float(wrap_angle(goal[2])))
    return np.concatenate([xy, theta[:, None]], axis=1)


def _neck(od, xy: np.ndarray, start, goal, robot: WheelchairParams, cfg: PlannerConfig):
    """The route's passage narrower than the chair needs (None: all wide enough)."""
    return narrowest_passage(od, xy, required_width(robot, cfg), cfg.passages.width_probe_m,
                             [start, goal], circumscribed_radius(robot))


def _blocked_neck(costmap: Costmap, od, start_cell, goal_cell, start, goal,
                  robot: WheelchairParams, cfg: PlannerConfig):
    """No path: the narrowest passage of the widest way through the inscribed-inflation cells
    (the lethal cells alone block it; :func:`widest_route_cells`), if that is what closed it."""
    reach = circumscribed_radius(robot)
    rows, cols = np.indices(costmap.data.shape)
    exempt = np.zeros(costmap.data.shape, dtype=bool)
    for pose in (start, goal):  # not judged near the ends, as in narrowest_passage
        centre = costmap.geometry.world_to_cell_float(pose[:2])
        exempt |= np.hypot(rows + 0.5 - centre[0], cols + 0.5 - centre[1]) * costmap.resolution \
            <= reach
    route = widest_route_cells(od, start_cell, goal_cell, exempt)
    if route is None:
        return None
    opened = np.where(costmap.data == INSCRIBED_INFLATED_OBSTACLE, MAX_NON_OBSTACLE, costmap.data)
    traversal = np.where(route, traversal_costs(opened, cfg), np.inf)
    try:
        cells, _ = astar(traversal, start_cell, goal_cell, cfg.heuristic, min_cost=1.0)
    except NoPathError:
        return None
    xy = costmap.geometry.cell_to_world(cells.astype(np.float64))
    # A* failed: the way is shut somewhere; the saddle measure catches what the ray misses
    return _neck(od, xy, start, goal, robot, cfg) or saddle_passage(
        od, cells, exempt, required_width(robot, cfg), cfg.passages.width_probe_m)


def _verdict(neck, robot: WheelchairParams, cfg: PlannerConfig) -> PassageTooNarrowError:
    return PassageTooNarrowError(neck.xy, neck.width, required_width(robot, cfg),
                                 robot.width, cfg.passages.min_margin_m)
