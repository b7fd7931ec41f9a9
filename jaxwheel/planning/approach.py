"""Heading-aware final approach: a small Hybrid-A* in (x, y, theta) with reverse and in-place turns.

The 2-D A* path ends at the goal position with the path's tangent heading; the controller then
turns in place to the goal heading. Beside shelves or in a tight corner that rotation sweeps the
footprint through obstacles. :func:`plan_approach` detects this (:func:`turn_in_place_free`) and
then plans the last metres in (x, y, theta):

- search *from the goal pose* backwards: every primitive is reversible (a forward arc driven
  backwards in time is a reverse arc with the same geometry), so the chain of nodes from a joined
  node back to the goal is, read forwards, the manoeuvre the chair drives;
- primitives: arcs of ``primitive_length_m`` at ``n_curvatures`` curvatures in [-max, max],
  driven forwards or (``reverse``) backwards, and (``rotate_in_place``) rotations by
  ``rotation_step_bins`` heading cells;
- closed set: a lattice of ``xy_resolution_m`` cells x ``heading_bins`` (continuous poses are
  kept per node, Hybrid-A* style, so the manoeuvre ends exactly at the goal);
- joined when a node lies within ``join_tolerance_m`` / ``join_heading_tolerance_rad`` of the
  chair's current pose, or of an A* path pose with the path's tangent heading (the chair arrives
  there driving forward along the path); the terminal cost adds the arc length of the A* path up
  to that pose, so the search minimises the whole drive;
- heuristic: distance to the nearest join pose plus its terminal cost (admissible: every motion
  costs at least its chord);
- collisions, sampled at most one map cell of footprint motion apart (:func:`pose_free`): the
  MPC's own measure (covering circles on the bilinear signed distance field of the costmap's
  lethal cells, :func:`circle_clearance`) must keep the required clearance, so the controller
  can follow the plan, and the exact footprint rectangle must not touch an obstacle cell
  (:func:`pose_clearance`, the simulator's collision rule); the required clearance relaxes near
  the goal (:func:`with_goal`) so a goal placed in a tight spot stays reachable;
- cost: arc length (x reverse_penalty backwards), a switch penalty per change of driving
  direction, in-place turning per radian, each raised where the clearance is below the
  preferred one (plans keep room for the controller where there is room);
- joins are rotate-straight-rotate links (drivable for any small offset).

Returned poses are chair poses: the heading is where the chair faces, so a segment whose
direction of travel is opposite the heading is driven in reverse, and consecutive poses at the
same position are an in-place rotation (see :mod:`jaxwheel.control.reference`).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import NamedTuple

import numba
import numpy as np

from jaxwheel import numba_cache  # noqa: F401  (kernels cached by source tree)
from jaxwheel.maps.costmap import signed_distance
from jaxwheel.maps.grid import LETHAL_OBSTACLE, NO_INFORMATION, Costmap
from jaxwheel.planning.config import ApproachConfig
from jaxwheel.planning.heap import heap_pop, heap_push
from jaxwheel.planning.path import wrap_angle
from jaxwheel.robot import WheelchairParams, circumscribed_radius, footprint_circles

# Worst-case amount (in cells) by which the bilinear SDF (cell-centre distances minus half a
# cell) can exceed the true distance to the nearest occupied cell square: sqrt(2)/2 from the
# centre-to-square distance, sqrt(2)/2 from interpolating a 1-Lipschitz field, minus the half
# cell the field already subtracts (slightly rounded up).
SDF_GRID_ERROR_CELLS = math.sqrt(2.0) - 0.5 + 1e-6

# Driving classes of a search step (the goal node has none; 3 = rotation is tested in _search).
_NONE, _FORWARD, _REVERSE, _ROTATE = 0, 1, 2, 3


class ApproachField(NamedTuple):
    """The local obstacle map the approach is checked on (a crop of the costmap around the goal).

    Local frame: x along the costmap's columns, y along its rows, origin at the crop's lower-left
    corner; ``to_local`` / ``to_world`` convert poses. ``occupied`` (H, W) are the obstacle cells
    (cell (r, c) is the square [c, c+1) x [r, r+1) times ``resolution``), ``values`` their signed
    distance field (jaxwheel.maps.sdf, for the fast test), ``rect`` the footprint (x_min, x_max,
    half_width, padding included), ``centres``/``radius`` covering circles of it.
    """

    occupied: np.ndarray
    values: np.ndarray
    resolution: float
    origin_world: np.ndarray  # (3,) world pose of the local frame
    rect: np.ndarray  # (3,) x_min, x_max, half_width (m)
    centres: np.ndarray  # (K,) covering-circle centres along the body x axis (m)
    radius: float
    required: float  # clearance the footprint must keep away from the goal (m)
    goal_xy: np.ndarray  # (2,) local goal position (centre of the relaxation near the goal)
    goal_floor: float  # clearance required at the goal itself (<= required)
    slope: float  # m of extra required clearance per m from the goal, up to ``required``
    sample_step: float  # max motion of any footprint point between collision samples (m)
    # The clearance measure: False = covering circles (the MPC's), True = the exact rectangle.
    exact: bool = False

    def to_local(self, poses: np.ndarray) -> np.ndarray:
        ox, oy, yaw = self.origin_world
        c, s = math.cos(yaw), math.sin(yaw)
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        dx, dy = poses[:, 0] - ox, poses[:, 1] - oy
        return np.stack([c * dx + s * dy, -s * dx + c * dy, wrap_angle(poses[:, 2] - yaw)], -1)

    def to_world(self, poses: np.ndarray) -> np.ndarray:
        ox, oy, yaw = self.origin_world
        c, s = math.cos(yaw), math.sin(yaw)
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        x, y = poses[:, 0], poses[:, 1]
        return np.stack([ox + c * x - s * y, oy + s * x + c * y, wrap_angle(poses[:, 2] + yaw)], -1)

    @property
    def reach(self) -> float:
        """Farthest footprint point from the rotation centre (m)."""
        x_min, x_max, hw = self.rect
        return float(math.hypot(max(abs(x_min), abs(x_max)), hw))


class Approach(NamedTuple):
    """Result of :func:`plan_approach`.

    ``poses``: (M, 3) world chair poses of the whole path (A* part, then the manoeuvre), or None
    when the plain A* path is kept. ``start_index``: index of the manoeuvre's first pose in
    ``poses`` (-1: none). ``note``: what happened (for logs). ``expansions``: search nodes
    expanded (0 when not searched).
    """

    poses: np.ndarray | None
    start_index: int
    note: str
    expansions: int = 0


def approach_field(
    costmap: Costmap, centre_xy, half_size_m: float, robot: WheelchairParams, cfg: ApproachConfig,
    allow_unknown: bool = True,
) -> ApproachField:
    """The costmap's lethal cells in a square of ``2 half_size_m`` around ``centre_xy``.

    Cells off the map count as obstacles (the chair stays on the map); unknown cells as free
    when ``allow_unknown`` (as the A* planner treats them), else as obstacles.
    """
    geom = costmap.geometry
    res = float(costmap.resolution)
    half = int(math.ceil(half_size_m / res)) + 1
    rc = geom.world_to_cell(np.asarray(centre_xy, dtype=np.float64))
    r0, c0 = int(rc[0]) - half, int(rc[1]) - half
    size = 2 * half + 1
    h, w = costmap.shape
    obstacle = np.ones((size, size), dtype=bool)
    rs, re, cs, ce = max(r0, 0), min(r0 + size, h), max(c0, 0), min(c0 + size, w)
    if rs < re and cs < ce:
        data = costmap.data[rs:re, cs:ce]
        lethal = data == LETHAL_OBSTACLE
        if not allow_unknown:
            lethal |= data == NO_INFORMATION
        obstacle[rs - r0 : re - r0, cs - c0 : ce - c0] = lethal
    values = _crop_sdf(obstacle, res)
    ox, oy, yaw = costmap.origin
    c, s = math.cos(yaw), math.sin(yaw)
    gx, gy = c0 * res, r0 * res
    origin = np.array([ox + c * gx - s * gy, oy + s * gx + c * gy, yaw])
    circles = robot  # (replace() re-validates the robot: ~0.1 ms of each replan's fields)
    if cfg.footprint_circles and cfg.footprint_circles != robot.n_footprint_circles:
        circles = replace(robot, n_footprint_circles=cfg.footprint_circles)
    centres, radius = footprint_circles(circles)
    pad = robot.footprint_padding
    rect = np.array([robot.footprint_x_min - pad, robot.footprint_x_max + pad,
                     robot.footprint_half_width + pad])
    required = float(cfg.clearance_m)
    return ApproachField(occupied=np.ascontiguousarray(obstacle),
                         values=np.ascontiguousarray(values), resolution=res, origin_world=origin,
                         rect=rect, centres=np.ascontiguousarray(np.asarray(centres)[:, 0]),
                         radius=float(radius), required=required, goal_xy=np.zeros(2),
                         goal_floor=min(required, float(cfg.goal_min_clearance_m)),
                         slope=float(cfg.goal_clearance_slope),
                         sample_step=res)  # samples at most one cell of motion apart


def _crop_sdf(obstacle: np.ndarray, res: float) -> np.ndarray:
    """The crop's signed distance field on the host, as jaxwheel.maps.sdf builds it (float32
    values, here as float64). Not through ``signed_distance_field``: its device copy was read
    straight back, and its transfer program compiled anew for every crop size (0.05-0.46 s
    each, ~8 sizes per paper_corridor episode, measured with jax_log_compiles)."""
    if not obstacle.any():
        return np.full(obstacle.shape, np.float32(res * float(sum(obstacle.shape))), np.float64)
    if obstacle.all():
        return np.full(obstacle.shape, np.float32(-0.5 * res), np.float64)
    return signed_distance(obstacle, res).astype(np.float32).astype(np.float64)


def with_goal(field: ApproachField, goal_world) -> ApproachField:
    """The field with its requirement relaxed near a goal pose: ``min(required, floor + slope *
    distance)``, floor = min(goal_min_clearance_m, the goal pose's own clearance) (the user asked
    for that pose; a mapped wall a cell thicker than the truth must not make it unreachable)."""
    goal_world = np.asarray(goal_world, dtype=np.float64).reshape(3)
    local = field.to_local(goal_world)[0]
    c_goal = float(circle_clearance(field, goal_world))
    floor = min(field.required, field.goal_floor, max(c_goal, 0.0))
    return field._replace(goal_xy=local[:2].copy(), goal_floor=floor)


# ----------------------------------------------------------------------------- compiled core


@numba.njit(cache=True, nogil=True, inline="always")
def _bilinear(values, res, x, y):  # pragma: no cover - compiled
    """Same interpolation as jaxwheel.maps.sdf.sdf_query (cell centres at integers + 0.5)."""
    h, w = values.shape
    fc = min(max(x / res - 0.5, 0.0), w - 1.0)
    fr = min(max(y / res - 0.5, 0.0), h - 1.0)
    r0 = min(max(int(math.floor(fr)), 0), max(h - 2, 0))
    c0 = min(max(int(math.floor(fc)), 0), max(w - 2, 0))
    r1 = min(r0 + 1, h - 1)
    c1 = min(c0 + 1, w - 1)
    tr = fr - r0
    tc = fc - c0
    top = values[r0, c0] * (1 - tc) + values[r0, c1] * tc
    bot = values[r1, c0] * (1 - tc) + values[r1, c1] * tc
    return top * (1 - tr) + bot * tr


@numba.njit(cache=True, nogil=True)
def _rect_clearance(occ, res, rect, x, y, th, cap):  # pragma: no cover - compiled
    """Exact distance (capped at ``cap``; 0 when touching) from the footprint rectangle at a
    local pose to the nearest occupied cell square; cells off the crop count as occupied.

    Overlap by separating axes (both squares' axes and the rectangle's); distance of disjoint
    convex polygons = the smallest vertex-to-polygon distance either way (as
    jaxwheel.sim.collision does, implemented independently here)."""
    h, w = occ.shape
    c, s = math.cos(th), math.sin(th)
    hl = 0.5 * (rect[1] - rect[0])
    hw = rect[2]
    cx = x + c * 0.5 * (rect[0] + rect[1])
    cy = y + s * 0.5 * (rect[0] + rect[1])
    ext_x = hl * abs(c) + hw * abs(s)
    ext_y = hl * abs(s) + hw * abs(c)
    half = 0.5 * res
    col0 = max(int(math.floor((cx - ext_x - cap) / res)), 0)
    col1 = min(int(math.floor((cx + ext_x + cap) / res)), w - 1)
    row0 = max(int(math.floor((cy - ext_y - cap) / res)), 0)
    row1 = min(int(math.floor((cy + ext_y + cap) / res)), h - 1)
    # Beyond the crop everything is occupied: the distance to it is the corners' distance to
    # the crop's border (0 once a corner is outside).
    border = cap
    for su in (-hl, hl):
        for sv in (-hw, hw):
            px = cx + c * su - s * sv
            py = cy + s * su + c * sv
            border = min(border, max(min(px, w * res - px, py, h * res - py), 0.0))
    if border <= 0.0:
        return 0.0
    cell_on_axis = half * (abs(c) + abs(s))
    best2 = border * border
    for r in range(row0, row1 + 1):
        qy = (r + 0.5) * res
        for q in range(col0, col1 + 1):
            if not occ[r, q]:
                continue
            qx = (q + 0.5) * res
            dx = qx - cx
            dy = qy - cy
            u = c * dx + s * dy  # square centre in the rectangle's frame
            v = -s * dx + c * dy
            if not (abs(dx) > ext_x + half or abs(dy) > ext_y + half
                    or abs(u) > hl + cell_on_axis or abs(v) > hw + cell_on_axis):
                return 0.0
            # Square corners to the rectangle.
            for sx in (-half, half):
                for sy in (-half, half):
                    pu = c * (dx + sx) + s * (dy + sy)
                    pv = -s * (dx + sx) + c * (dy + sy)
                    a = max(abs(pu) - hl, 0.0)
                    b = max(abs(pv) - hw, 0.0)
                    d2 = a * a + b * b
                    if d2 < best2:
                        best2 = d2
            # Rectangle corners to the square.
            for su in (-hl, hl):
                for sv in (-hw, hw):
                    px = cx + c * su - s * sv
                    py = cy + s * su + c * sv
                    a = max(abs(px - qx) - half, 0.0)
                    b = max(abs(py - qy) - half, 0.0)
                    d2 = a * a + b * b
                    if d2 < best2:
                        best2 = d2
    return math.sqrt(best2)


class CollisionModel(NamedTuple):
    """What the search (:func:`_search`) reads of an :class:`ApproachField` (numba takes
    NamedTuples of arrays and scalars): its obstacle cells and their SDF, the footprint rectangle
    and covering circles, and the clearance funnel (required, goal x, goal y, floor, slope; see
    :func:`with_goal`)."""

    occupied: np.ndarray
    values: np.ndarray
    resolution: float
    rect: np.ndarray
    centres: np.ndarray
    radius: float
    funnel: np.ndarray
    exact: bool


class Primitives(NamedTuple):
    """The motion primitives in the *search* direction (from the goal backwards in time), one
    entry per primitive: signed arc length (m), curvature (1/m), in-place rotation (rad, arcs:
    0), driving class (_FORWARD, _REVERSE, _ROTATE), cost (m) and number of collision samples."""

    length: np.ndarray
    curvature: np.ndarray
    rotation: np.ndarray
    klass: np.ndarray
    cost: np.ndarray
    n_samples: np.ndarray


class SearchSettings(NamedTuple):
    """The scalars of the search (from :class:`ApproachConfig` and the field)."""

    xy_resolution: float  # lattice cell (m)
    n_heading: int  # lattice heading bins
    join_tol: float  # m
    join_heading_tol: float  # rad
    switch_penalty: float  # m per change of driving direction
    max_expansions: int
    step: float  # max footprint motion between collision samples (m)
    reach: float  # farthest footprint point from the rotation centre (m)
    allow_reverse: bool
    reverse_penalty: float
    rotation_cost: float  # m per rad
    preferred: float  # preferred clearance (m)
    clearance_weight: float
    turn_clearance_weight: float  # extra for arcs and rotations below the preferred clearance
    obstacle_heuristic: bool  # the heuristic is the 2-D grid (``_holonomic_costs``) handed in
    direct_join: bool  # joins are one interpolated segment (else rotate-straight-rotate)
    join_lateral_ratio: float  # a direct join's sideways offset / its length along (at most)


@numba.njit(cache=True, nogil=True)
def _circle_clearance(values, res, centres, radius, x, y, th):  # pragma: no cover - compiled
    """The MPC's clearance of a local pose: smallest bilinear SDF at the covering circles' centres
    minus their radius."""
    c, s = math.cos(th), math.sin(th)
    lower = np.inf
    for k in range(centres.shape[0]):
        d = _bilinear(values, res, x + c * centres[k], y + s * centres[k]) - radius
        if d < lower:
            lower = d
    return lower


@numba.njit(cache=True, nogil=True)
def _pose_ok(occ, values, res, rect, centres, radius, x, y, th, required,
             exact):  # pragma: no cover - compiled
    """Whether a local pose keeps ``required`` clearance and the exact rectangle does not touch
    an obstacle cell. ``exact`` False: the clearance is the MPC's covering-circle measure
    (circles on the bilinear SDF, so the controller can follow the plan); True: the exact
    rectangle's distance to the obstacle cells (narrow passages, jaxwheel.planning.passages).

    The exact test is skipped when the circles prove it: they contain the rectangle, and the
    bilinear SDF exceeds the true distance by at most (sqrt 2 - 1/2) cells."""
    lower = _circle_clearance(values, res, centres, radius, x, y, th)
    proven = lower - SDF_GRID_ERROR_CELLS * res
    if exact:
        if proven >= required and proven > 0.0:
            return True
        d = _rect_clearance(occ, res, rect, x, y, th, max(required, 0.0) + res)
        return d > 0.0 and d >= required
    if lower < required:
        return False
    if proven > 0.0:
        return True
    return _rect_clearance(occ, res, rect, x, y, th, res) > 0.0


@numba.njit(cache=True, nogil=True, inline="always")
def _required(funnel, x, y):  # pragma: no cover - compiled
    """Required clearance at a local position: funnel = (required, goal x, goal y, floor,
    slope)."""
    return min(funnel[0], funnel[3] + funnel[4] * math.hypot(x - funnel[1], y - funnel[2]))


@numba.njit(cache=True, nogil=True)
def _clearances(occ, res, rect, poses, cap):  # pragma: no cover - compiled
    out = np.empty(poses.shape[0])
    for i in range(poses.shape[0]):
        out[i] = _rect_clearance(occ, res, rect, poses[i, 0], poses[i, 1], poses[i, 2], cap)
    return out


@numba.njit(cache=True, nogil=True)
def _circle_clearances(values, res, centres, radius, poses):  # pragma: no cover - compiled
    out = np.empty(poses.shape[0])
    for i in range(poses.shape[0]):
        out[i] = _circle_clearance(values, res, centres, radius, poses[i, 0], poses[i, 1],
                                   poses[i, 2])
    return out


@numba.njit(cache=True, nogil=True)
def _poses_ok(occ, values, res, rect, centres, radius, poses, required,
              exact):  # pragma: no cover - compiled
    out = np.empty(poses.shape[0], dtype=np.bool_)
    for i in range(poses.shape[0]):
        out[i] = _pose_ok(occ, values, res, rect, centres, radius, poses[i, 0], poses[i, 1],
                          poses[i, 2], required[i], exact)
    return out


@numba.njit(cache=True, nogil=True, inline="always")
def _arc_pose(x, y, th, kappa, s):  # pragma: no cover - compiled
    """Pose after signed arc length s along curvature kappa (exact unicycle arc)."""
    if abs(kappa) < 1e-9:
        return x + s * math.cos(th), y + s * math.sin(th), th
    th1 = th + kappa * s
    return (x + (math.sin(th1) - math.sin(th)) / kappa,
            y - (math.cos(th1) - math.cos(th)) / kappa, th1)


@numba.njit(cache=True, nogil=True, inline="always")
def _wrap(a):  # pragma: no cover - compiled
    # [-pi, pi) by floor, not angles.wrap_njit: they differ at and near +-pi, where the lattice
    # bins and the turn directions of the links are decided, so the manoeuvres stay bit for bit.
    return a - 2.0 * math.pi * math.floor((a + math.pi) / (2.0 * math.pi))


@numba.njit(cache=True, nogil=True)
def _primitive_clearance(occ, values, res, rect, centres, radius, funnel, exact, x, y, th,
                         prim_s, prim_k, prim_rot, n_sub):  # pragma: no cover - compiled
    """Smallest circle clearance over the collision samples of one primitive from (x, y, th),
    or -inf when a sample violates its requirement."""
    lowest = np.inf
    for j in range(1, n_sub + 1):
        t = j / n_sub
        if prim_rot != 0.0:
            px, py, pth = x, y, th + t * prim_rot
        else:
            px, py, pth = _arc_pose(x, y, th, prim_k, t * prim_s)
        if not _pose_ok(occ, values, res, rect, centres, radius, px, py, pth,
                        _required(funnel, px, py), exact):
            return -np.inf
        lowest = min(lowest, _circle_clearance(values, res, centres, radius, px, py, pth))
    return lowest


@numba.njit(cache=True, nogil=True)
def _segment_free(occ, values, res, rect, centres, radius, funnel, exact, x0, y0, th0, x1, y1,
                  th1, step, reach):  # pragma: no cover - compiled
    """Linear interpolation between two poses, sampled so no footprint point moves > step."""
    dth = _wrap(th1 - th0)
    motion = math.hypot(x1 - x0, y1 - y0) + reach * abs(dth)
    n = max(1, int(math.ceil(motion / step)))
    for j in range(1, n + 1):
        t = j / n
        px, py = x0 + t * (x1 - x0), y0 + t * (y1 - y0)
        if not _pose_ok(occ, values, res, rect, centres, radius, px, py, th0 + t * dth,
                        _required(funnel, px, py), exact):
            return False
    return True


@numba.njit(cache=True, nogil=True)
def _join_heading(tx, ty, tth, x, y, allow_reverse):  # pragma: no cover - compiled
    """Heading of the straight link from a target pose to (x, y) and whether it is driven
    forwards (the direction needing the smaller turn at the target)."""
    if math.hypot(x - tx, y - ty) < 1e-9:
        return tth, True
    phi = math.atan2(y - ty, x - tx)
    if allow_reverse and math.cos(phi - tth) < 0.0:
        return _wrap(phi + math.pi), False
    return phi, True


def _heuristic_free_above(field: ApproachField, xy_res: float) -> float:
    """SDF (at lattice cell centres) below which no pose keeping the required clearance has its
    rotation centre in that cell: the centre lies at least the smallest centre-to-edge distance
    inside the rectangle, less half a lattice diagonal and the bilinear field's error."""
    x_min, x_max, hw = field.rect
    inner = min(-x_min, x_max, hw) if x_min < 0 < x_max else 0.0
    floor = min(field.required, field.goal_floor)
    return inner + max(floor, 0.0) - xy_res * math.sqrt(0.5) - SDF_GRID_ERROR_CELLS * \
        field.resolution


@numba.njit(cache=True, nogil=True)
def _holonomic_costs(values, res, xy_res, free_above, targets, target_cost):  # pragma: no cover
    """Obstacle-aware heuristic on the search lattice: the cheapest 8-connected distance (x the
    octile-to-Euclidean bound 1/1.0824, so it stays a lower bound) from any target (plus its
    terminal cost) through cells whose SDF exceeds ``free_above``; inf where none leads."""
    h, w = values.shape
    nx = int(math.ceil(w * res / xy_res))
    ny = int(math.ceil(h * res / xy_res))
    dist = np.full((ny, nx), np.inf)
    free = np.zeros((ny, nx), dtype=np.bool_)
    for iy in range(ny):
        for ix in range(nx):
            free[iy, ix] = _bilinear(values, res, (ix + 0.5) * xy_res, (iy + 0.5) * xy_res) \
                > free_above
    cap = 8 * nx * ny + targets.shape[0] + 1
    keys = np.empty(cap)
    items = np.empty(cap, dtype=np.int64)
    size = 0
    for i in range(targets.shape[0]):
        ix = min(max(int(targets[i, 0] / xy_res), 0), nx - 1)
        iy = min(max(int(targets[i, 1] / xy_res), 0), ny - 1)
        if target_cost[i] < dist[iy, ix]:
            dist[iy, ix] = target_cost[i]
            size = heap_push(keys, keys, items, size, target_cost[i], target_cost[i],
                             iy * nx + ix)
    scale = 1.0 / 1.0824
    while size > 0:
        d, _, item, size = heap_pop(keys, keys, items, size)
        iy, ix = item // nx, item % nx
        if d > dist[iy, ix]:
            continue
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                jy, jx = iy + dy, ix + dx
                if (dx == 0 and dy == 0) or jy < 0 or jx < 0 or jy >= ny or jx >= nx:
                    continue
                if not free[jy, jx]:
                    continue
                nd = d + scale * xy_res * (1.4142135623730951 if dx != 0 and dy != 0 else 1.0)
                if nd < dist[jy, jx] and size < cap:
                    dist[jy, jx] = nd
                    size = heap_push(keys, keys, items, size, nd, nd, jy * nx + jx)
    return dist


@numba.njit(cache=True, nogil=True)
def _join_drivable(tx, ty, tth, x, y, th, ratio):  # pragma: no cover - compiled
    """Whether a direct join from (tx, ty, tth) to (x, y, th) is drivable: its sideways offset
    across the mean of the two headings is at most ``ratio`` x its length along it (an arc's
    chord lies along that mean; a sideways step, which a chair cannot make, does not)."""
    mean = tth + 0.5 * _wrap(th - tth)
    dx, dy = x - tx, y - ty
    along = dx * math.cos(mean) + dy * math.sin(mean)
    across = -dx * math.sin(mean) + dy * math.cos(mean)
    return abs(across) <= ratio * abs(along)


@numba.njit(cache=True, nogil=True)
def _search(model, prims, cfg, goal, targets, target_cost, hgrid):  # pragma: no cover
    """Hybrid-A* from ``goal`` to any target. Returns (status, terminal node, target index,
    node arrays x, y, th, parent, primitive, expansions); status 1 found, 0 exhausted, 2 open
    list empty.

    Heap entries are a node and a target index (-1: expand the node; >= 0: the node joined that
    target and f is the whole cost), packed into one item ``node * n_slots + target + 1``; they
    have no tie-break (keys passed as their own ties, see jaxwheel.planning.heap). The arguments
    are unpacked into locals here, and the per-sample helpers take plain arrays: handing the
    NamedTuples on to them made the search ~20 % slower (bay world of tests/planning).
    """
    occ, values, res, rect, centres, radius, funnel, exact = model
    prim_s, prim_k, prim_rot, prim_class, prim_cost, prim_nsub = prims
    (xy_res, n_heading, join_tol, join_heading_tol, switch_penalty, max_expansions, step, reach,
     allow_reverse, reverse_penalty, rotation_cost, preferred, clearance_weight,
     turn_clearance_weight, obstacle_heuristic, direct_join, join_lateral_ratio) = cfg
    h, w = values.shape
    nx = int(math.ceil(w * res / xy_res))
    ny = int(math.ceil(h * res / xy_res))
    n_prims = prim_s.shape[0]
    best = np.full(nx * ny * n_heading, np.inf)
    closed = np.zeros(nx * ny * n_heading, dtype=np.uint8)
    cap = max_expansions * n_prims + 2
    nd_x = np.empty(cap)
    nd_y = np.empty(cap)
    nd_th = np.empty(cap)
    nd_g = np.empty(cap)
    nd_parent = np.empty(cap, dtype=np.int64)
    nd_prim = np.empty(cap, dtype=np.int64)
    nd_class = np.empty(cap, dtype=np.int64)
    heap_f = np.empty(2 * cap + targets.shape[0] + 1, dtype=np.float64)
    heap_item = np.empty(heap_f.shape[0], dtype=np.int64)
    size = 0
    n_nodes = 0
    n_slots = targets.shape[0] + 1
    bin_w = 2.0 * math.pi / n_heading

    # Root: the goal.
    nd_x[0], nd_y[0], nd_th[0], nd_g[0] = goal[0], goal[1], goal[2], 0.0
    nd_parent[0], nd_prim[0], nd_class[0] = -1, -1, 0
    n_nodes = 1
    expansions = 0

    def push(f, node, tgt, size):
        return heap_push(heap_f, heap_f, heap_item, size, f, f, node * n_slots + tgt + 1)

    def heuristic(x, y):
        if obstacle_heuristic:
            return hgrid[min(int(y / xy_res), ny - 1), min(int(x / xy_res), nx - 1)]
        hbest = np.inf
        for i in range(targets.shape[0]):
            d = math.hypot(x - targets[i, 0], y - targets[i, 1]) + target_cost[i]
            if d < hbest:
                hbest = d
        return hbest

    def try_join(node, size):
        x, y, th = nd_x[node], nd_y[node], nd_th[node]
        for i in range(targets.shape[0]):
            tx, ty, tth = targets[i, 0], targets[i, 1], targets[i, 2]
            d = math.hypot(x - tx, y - ty)
            if d > join_tol or abs(_wrap(th - tth)) > join_heading_tol:
                continue
            if direct_join:
                # One interpolated segment (position and heading): no stop to turn in place
                # for a centimetre of offset (the narrow-passage search's joins).
                ahead = (x - tx) * math.cos(tth) + (y - ty) * math.sin(tth) >= 0.0
                if not (ahead or allow_reverse) or not _join_drivable(
                        tx, ty, tth, x, y, th, join_lateral_ratio) or not _segment_free(
                        occ, values, res, rect, centres, radius, funnel, exact, tx, ty, tth, x, y,
                        th, step, reach):
                    continue
                cost = d * (1.0 if ahead else reverse_penalty) + rotation_cost * abs(
                    _wrap(th - tth))
                if size < heap_f.shape[0]:
                    size = push(nd_g[node] + cost + target_cost[i], node, i, size)
                continue
            # Rotate at the target, drive straight, rotate at the node: drivable for any
            # small offset (a straight sideways link would not be).
            h, forward = _join_heading(tx, ty, tth, x, y, allow_reverse)
            if not _segment_free(occ, values, res, rect, centres, radius, funnel, exact,
                                 tx, ty, tth, tx, ty, h, step, reach):
                continue
            if not _segment_free(occ, values, res, rect, centres, radius, funnel, exact,
                                 tx, ty, h, x, y, h, step, reach):
                continue
            if not _segment_free(occ, values, res, rect, centres, radius, funnel, exact,
                                 x, y, h, x, y, th, step, reach):
                continue
            cost = d * (1.0 if forward else reverse_penalty) + rotation_cost * (
                abs(_wrap(h - tth)) + abs(_wrap(th - h)))
            if size < heap_f.shape[0]:
                size = push(nd_g[node] + cost + target_cost[i], node, i, size)
        return size

    size = push(heuristic(goal[0], goal[1]), 0, -1, size)
    size = try_join(0, size)
    while size > 0:
        _, _, item, size = heap_pop(heap_f, heap_f, heap_item, size)
        node = item // n_slots
        tgt = item - node * n_slots - 1
        if tgt >= 0:
            return 1, node, tgt, nd_x[:n_nodes], nd_y[:n_nodes], nd_th[:n_nodes], \
                nd_parent[:n_nodes], nd_prim[:n_nodes], expansions
        x, y, th = nd_x[node], nd_y[node], nd_th[node]
        ix = int(x / xy_res)
        iy = int(y / xy_res)
        ih = int(math.floor(_wrap(th) / bin_w + 0.5)) % n_heading
        key = (iy * nx + ix) * n_heading + ih
        if node != 0:
            if closed[key] != 0:
                continue
            closed[key] = 1
        if expansions >= max_expansions:
            return 0, -1, -1, nd_x[:n_nodes], nd_y[:n_nodes], nd_th[:n_nodes], \
                nd_parent[:n_nodes], nd_prim[:n_nodes], expansions
        expansions += 1
        g = nd_g[node]
        cls_here = nd_class[node]
        for p in range(n_prims):
            if prim_rot[p] != 0.0:
                cx, cy, cth = x, y, th + prim_rot[p]
            else:
                cx, cy, cth = _arc_pose(x, y, th, prim_k[p], prim_s[p])
            if cx < 0.0 or cy < 0.0 or cx >= w * res or cy >= h * res:
                continue
            cth = _wrap(cth)
            cix = int(cx / xy_res)
            ciy = int(cy / xy_res)
            cih = int(math.floor(cth / bin_w + 0.5)) % n_heading
            ckey = (ciy * nx + cix) * n_heading + cih
            if closed[ckey] != 0:
                continue
            g_new = g + prim_cost[p]
            if cls_here != 0 and cls_here != prim_class[p] and prim_class[p] != 3 \
                    and cls_here != 3:
                g_new += switch_penalty
            if g_new >= best[ckey]:
                continue
            lowest = _primitive_clearance(occ, values, res, rect, centres, radius, funnel, exact,
                                          x, y, th, prim_s[p], prim_k[p], prim_rot[p], prim_nsub[p])
            if lowest == -np.inf:
                continue
            # Prefer room: a primitive closer than preferred_clearance costs up to
            # (1 + clearance_weight) times its length.
            tight = max(0.0, 1.0 - lowest / preferred)
            g_new += prim_cost[p] * clearance_weight * tight
            if prim_k[p] != 0.0 or prim_rot[p] != 0.0:
                # Turning where it is tight: align before a passage rather than in it.
                g_new += prim_cost[p] * turn_clearance_weight * tight
            if g_new >= best[ckey]:
                continue
            best[ckey] = g_new
            if n_nodes >= cap:
                continue
            k = n_nodes
            n_nodes += 1
            nd_x[k], nd_y[k], nd_th[k], nd_g[k] = cx, cy, cth, g_new
            nd_parent[k], nd_prim[k], nd_class[k] = node, p, prim_class[p]
            if size + targets.shape[0] + 1 >= heap_f.shape[0]:
                continue
            size = push(g_new + heuristic(cx, cy), k, -1, size)
            size = try_join(k, size)
    return 2, -1, -1, nd_x[:n_nodes], nd_y[:n_nodes], nd_th[:n_nodes], nd_parent[:n_nodes], \
        nd_prim[:n_nodes], expansions


# ----------------------------------------------------------------------------- public API


def pose_clearance(field: ApproachField, poses_world: np.ndarray, cap: float = 1.0) -> np.ndarray:
    """Exact clearance (m, capped at ``cap``; 0 when touching) of the footprint rectangle at world
    poses (..., 3) from the field's obstacle cells."""
    poses_world = np.asarray(poses_world, dtype=np.float64)
    local = field.to_local(poses_world.reshape(-1, 3))
    out = _clearances(field.occupied, field.resolution, field.rect, np.ascontiguousarray(local),
                      float(cap))
    return out.reshape(poses_world.shape[:-1])


def _collision_model(field: ApproachField) -> CollisionModel:
    funnel = np.array([field.required, field.goal_xy[0], field.goal_xy[1], field.goal_floor,
                       field.slope])
    return CollisionModel(field.occupied, field.values, field.resolution, field.rect,
                          field.centres, field.radius, funnel, bool(field.exact))


def required_clearance(field: ApproachField, poses_world: np.ndarray) -> np.ndarray:
    """Clearance (m) each pose (..., 3) must keep: ``required``, relaxed near the goal."""
    poses_world = np.asarray(poses_world, dtype=np.float64)
    local = field.to_local(poses_world.reshape(-1, 3))
    dist = np.hypot(local[:, 0] - field.goal_xy[0], local[:, 1] - field.goal_xy[1])
    out = np.minimum(field.required, field.goal_floor + field.slope * dist)
    return out.reshape(poses_world.shape[:-1])


def circle_clearance(field: ApproachField, poses_world: np.ndarray) -> np.ndarray:
    """The MPC's clearance (m) of world poses (..., 3): covering circles on the bilinear SDF."""
    poses_world = np.asarray(poses_world, dtype=np.float64)
    local = field.to_local(poses_world.reshape(-1, 3))
    out = _circle_clearances(field.values, field.resolution, field.centres, field.radius,
                             np.ascontiguousarray(local))
    return out.reshape(poses_world.shape[:-1])


def pose_free(field: ApproachField, poses_world: np.ndarray,
              required: np.ndarray | float | None = None) -> np.ndarray:
    """The approach's collision test of world poses (..., 3): circle clearance >= ``required``
    (default: :func:`required_clearance`) and the exact rectangle touching no obstacle cell."""
    poses_world = np.asarray(poses_world, dtype=np.float64)
    if required is None:
        required = required_clearance(field, poses_world)
    required = np.broadcast_to(np.asarray(required, dtype=np.float64), poses_world.shape[:-1])
    local = field.to_local(poses_world.reshape(-1, 3))
    out = _poses_ok(field.occupied, field.values, field.resolution, field.rect, field.centres,
                    field.radius, np.ascontiguousarray(local),
                    np.ascontiguousarray(required.reshape(-1)), bool(field.exact))
    return out.reshape(poses_world.shape[:-1])


def rotation_sweep(xy, theta_from: float, theta_to: float, step_rad: float) -> np.ndarray:
    """Poses (n, 3) turning in place at ``xy`` from ``theta_from`` to ``theta_to`` the short way,
    at most ``step_rad`` apart, both ends included."""
    delta = float(wrap_angle(theta_to - theta_from))
    n = max(1, int(math.ceil(abs(delta) / step_rad)))
    th = theta_from + delta * np.linspace(0.0, 1.0, n + 1)
    return np.concatenate([np.broadcast_to(np.asarray(xy, float)[:2], (n + 1, 2)),
                           wrap_angle(th)[:, None]], axis=1)


def turn_in_place_free(field: ApproachField, xy, theta_from: float, theta_to: float,
                       required: float | None = None) -> bool:
    """Whether turning in place at ``xy`` from ``theta_from`` to ``theta_to`` (short way) keeps
    ``required`` clearance (default: the field's requirement at those poses) at every sample
    (samples move no footprint point more than the sample step)."""
    sweep = rotation_sweep(xy, theta_from, theta_to, field.sample_step / field.reach)
    return bool(np.all(pose_free(field, sweep, required)))


def _primitives(cfg: ApproachConfig, step: float, reach: float) -> Primitives:
    """Primitive tables in the *search* direction (from the goal backwards in time)."""
    s_list, k_list, r_list, cls, cost, nsub = [], [], [], [], [], []
    curvatures = np.linspace(-cfg.max_curvature, cfg.max_curvature, cfg.n_curvatures)
    if cfg.n_curvatures == 1:
        curvatures = np.zeros(1)
    length = cfg.primitive_length_m
    # Searching backwards along -heading = driving forwards into the parent pose.
    signs = [(-1.0, _FORWARD, 1.0)]
    if cfg.reverse:
        signs.append((1.0, _REVERSE, cfg.reverse_penalty))
    for sign, klass, mult in signs:
        for kappa in curvatures:
            s_list.append(sign * length)
            k_list.append(float(kappa))
            r_list.append(0.0)
            cls.append(klass)
            cost.append(length * mult)
            motion = length * (1.0 + reach * abs(kappa))  # farthest footprint point's travel
            nsub.append(max(1, int(math.ceil(motion / step))))
    if cfg.rotate_in_place:
        angle = cfg.rotation_step_bins * 2.0 * math.pi / cfg.heading_bins
        for sign in (-1.0, 1.0):
            s_list.append(0.0)
            k_list.append(0.0)
            r_list.append(sign * angle)
            cls.append(_ROTATE)
            cost.append(cfg.rotation_cost_m_per_rad * angle)
            nsub.append(max(1, int(math.ceil(reach * angle / step))))
    return Primitives(np.array(s_list), np.array(k_list), np.array(r_list),
                      np.array(cls, np.int64), np.array(cost), np.array(nsub, np.int64))


def _search_settings(cfg: ApproachConfig, step: float, reach: float) -> SearchSettings:
    return SearchSettings(
        float(cfg.xy_resolution_m), int(cfg.heading_bins), float(cfg.join_tolerance_m),
        float(cfg.join_heading_tolerance_rad), float(cfg.switch_penalty_m),
        int(cfg.max_expansions), float(step), float(reach), bool(cfg.reverse),
        float(cfg.reverse_penalty), float(cfg.rotation_cost_m_per_rad),
        float(cfg.preferred_clearance_m), float(cfg.clearance_weight),
        float(cfg.turn_clearance_weight), bool(cfg.obstacle_heuristic), bool(cfg.direct_join),
        float(cfg.direct_join_lateral_ratio))


def _segment_poses(x, y, th, s, kappa, rot, spacing: float, rot_step: float) -> np.ndarray:
    """Poses along one primitive from (x, y, th), excluding the start, ending at its end."""
    if rot != 0.0:
        n = max(1, int(math.ceil(abs(rot) / rot_step)))
        t = np.arange(1, n + 1) / n
        return np.stack([np.full(n, x), np.full(n, y), th + t * rot], -1)
    n = max(1, int(math.ceil(abs(s) / spacing)))
    out = [(_arc_pose(x, y, th, kappa, s * j / n)) for j in range(1, n + 1)]
    return np.array(out, dtype=np.float64)


def search_manoeuvre(field: ApproachField, cfg: ApproachConfig, root_world, targets_world,
                     target_costs, spacing_m: float):
    """Hybrid-A* on ``field`` from ``root_world`` (the pose to arrive at, searched backwards) to
    any of ``targets_world`` (K, 3) (join poses, each with a terminal cost in m).

    Returns ``(poses, target index, expansions, status)``: the manoeuvre's world poses in
    driving order (the joined node first, ``root_world`` exactly last) or None, and the search
    status (1 found, 0 budget exhausted, 2 no collision-free manoeuvre).
    """
    root_world = np.asarray(root_world, dtype=np.float64).reshape(3)
    reach = field.reach
    targets = field.to_local(np.asarray(targets_world, dtype=np.float64))
    root_local = field.to_local(root_world)[0]
    prims = _primitives(cfg, field.sample_step, reach)
    target_costs = np.ascontiguousarray(np.asarray(target_costs, dtype=np.float64))
    targets = np.ascontiguousarray(targets)
    hgrid = np.zeros((1, 1))
    if cfg.obstacle_heuristic:
        hgrid = _holonomic_costs(field.values, field.resolution, cfg.xy_resolution_m,
                                 _heuristic_free_above(field, cfg.xy_resolution_m), targets,
                                 target_costs)
    status, term, tgt, nx_, ny_, nth, parent, prim, expansions = _search(
        _collision_model(field), prims, _search_settings(cfg, field.sample_step, reach),
        root_local, targets, target_costs, hgrid)
    if status != 1:
        return None, -1, int(expansions), int(status)
    # The manoeuvre in driving order: terminal node -> ... -> root (each step reverses the
    # search primitive that created the child).
    rot_step = field.sample_step / reach
    chain = []
    node = term
    while node >= 0:
        chain.append(node)
        node = parent[node]
    local = [np.array([[nx_[term], ny_[term], nth[term]]])]
    for child in chain[:-1]:
        p = prim[child]
        par = parent[child]
        # Drive from the child to the parent: the inverse primitive from the child's pose.
        seg_poses = _segment_poses(nx_[child], ny_[child], nth[child], -prims.length[p],
                                   prims.curvature[p], -prims.rotation[p], spacing_m, rot_step)
        seg_poses[-1] = (nx_[par], ny_[par], nth[par])
        local.append(seg_poses)
    manoeuvre = field.to_world(np.concatenate(local))
    manoeuvre[-1] = root_world
    return manoeuvre, int(tgt), int(expansions), 1


def _link_poses(target: np.ndarray, node: np.ndarray, allow_reverse: bool, spacing: float,
                rot_step: float) -> np.ndarray:
    """Poses of the rotate-straight-rotate link from a join target to the manoeuvre's first
    node (the target itself excluded, the node included)."""
    h, _ = _join_heading(target[0], target[1], target[2], node[0], node[1], allow_reverse)
    turn1 = _segment_poses(target[0], target[1], target[2], 0.0, 0.0,
                           float(wrap_angle(h - target[2])), spacing, rot_step)
    d = float(np.hypot(node[0] - target[0], node[1] - target[1]))
    n = max(1, int(math.ceil(d / spacing)))
    t = np.arange(1, n + 1) / n
    straight = np.stack([target[0] + t * (node[0] - target[0]),
                         target[1] + t * (node[1] - target[1]), np.full(n, h)], -1)
    turn2 = _segment_poses(node[0], node[1], h, 0.0, 0.0, float(wrap_angle(node[2] - h)),
                           spacing, rot_step)
    return np.concatenate([turn1, straight, turn2])


def direct_link_poses(target: np.ndarray, node: np.ndarray, spacing: float) -> np.ndarray:
    """Poses of a direct join (``direct_join``): position and heading interpolated from the
    target (excluded) to the node (included), at most ``spacing`` apart."""
    d = float(np.hypot(node[0] - target[0], node[1] - target[1]))
    n = max(1, int(math.ceil(d / spacing)))
    t = np.arange(1, n + 1)[:, None] / n
    dth = float(wrap_angle(node[2] - target[2]))
    return np.concatenate([target[None, :2] + t * (node[None, :2] - target[None, :2]),
                           target[2] + t * dth], axis=1)


def _drop_repeats(poses: np.ndarray) -> np.ndarray:
    """Remove poses equal (position and heading) to their predecessor."""
    same = (np.hypot(*np.diff(poses[:, :2], axis=0).T) < 1e-9) & (
        np.abs(wrap_angle(np.diff(poses[:, 2]))) < 1e-9)
    return np.concatenate([poses[:1], poses[1:][~same]])


def drivable_settings(cfg: ApproachConfig, robot: WheelchairParams) -> ApproachConfig:
    """The search settings the robot can drive: no reverse primitives or joins for a robot that
    cannot reverse (``v_min >= 0``, BARN's Jackal). With them barn_192's passage manoeuvre
    backed up 0.2 m the Jackal could not drive: it stood there until 'no progress'."""
    if cfg.reverse and robot.v_min >= 0.0:
        return replace(cfg, reverse=False)
    return cfg


def plan_approach(
    costmap: Costmap,
    path_poses: np.ndarray,
    current_pose,
    goal_pose,
    robot: WheelchairParams,
    cfg: ApproachConfig,
    spacing_m: float = 0.05,
    allow_unknown: bool = True,
    committed: bool = False,
    first_join_index: int = 0,
) -> Approach:
    """The heading-aware final approach for an A* path (see the module docstring).

    Args:
        costmap: the planner's costmap (its lethal cells are the obstacles).
        path_poses: (M, 3) the A* path (tangent headings), start to goal.
        current_pose: (3,) the chair's pose (a join target with its own heading).
        goal_pose: (3,) the goal (its heading is the one to arrive with).
        robot: footprint (covering circles, padding included).
        cfg: search settings. spacing_m: pose spacing of the manoeuvre (the planner's).
        allow_unknown: unknown costmap cells count as free (the planner's ``allow_unknown``).
        committed: the chair is already driving an approach to this goal: skip the turn-in-place
            test and continue it (a replan from part-way through a manoeuvre sees a different
            A* arrival; switching plans there would strand the chair).
        first_join_index: path poses before it are no join targets (they belong to a narrow
            passage's manoeuvre, jaxwheel.planning.passages, whose headings are not tangents).

    Returns:
        :class:`Approach`; ``poses`` is None when the turn in place at the goal is free (nothing
        to do), the goal pose itself lacks the clearance, or the search fails (``note`` says).
    """
    path_poses = np.asarray(path_poses, dtype=np.float64).reshape(-1, 3)
    goal = np.asarray(goal_pose, dtype=np.float64).reshape(3).copy()
    goal[2] = float(wrap_angle(goal[2]))
    current = np.asarray(current_pose, dtype=np.float64).reshape(3)
    cfg = drivable_settings(cfg, robot)
    if not cfg.enabled or len(path_poses) == 0:
        return Approach(None, -1, "approach disabled" if not cfg.enabled else "empty path")
    goal_xy = path_poses[-1, :2]  # the goal position the planner resolved (nearest_free)
    goal = np.array([goal_xy[0], goal_xy[1], goal[2]])
    # The turn-in-place test needs the field only within the footprint's reach of the goal
    # (plus the clearance, and a margin so the crop's occupied border is never the nearest
    # obstacle that matters): a small crop, so replans whose turn is free stay cheap.
    reach = circumscribed_radius(robot)
    near = approach_field(costmap, goal_xy, reach + max(cfg.clearance_m, 0.0) + 0.5, robot, cfg,
                          allow_unknown)
    c_goal = float(circle_clearance(near, goal))
    if not (c_goal >= 0.0 and pose_clearance(near, goal, cap=near.resolution) > 0.0):
        return Approach(None, -1, f"goal pose overlaps mapped obstacles (covering-circle "
                                  f"clearance {c_goal:.3f} m)")

    # Arrival heading of the plain plan: the chord of its last primitive_length_m (or the
    # current heading). The chair arrives within arrival_heading_tolerance_rad of it and turns
    # the short way, so every such start must have a free sweep.
    seg = np.hypot(*np.diff(path_poses[:, :2], axis=0).T)
    back = np.concatenate([[0.0], np.cumsum(seg[::-1])])[::-1]  # arc length to the end
    i_arr = int(np.searchsorted(-back, -cfg.primitive_length_m))  # first pose within it
    i_arr = min(i_arr, len(path_poses) - 2) if len(path_poses) >= 2 else 0
    chord = path_poses[-1, :2] - path_poses[i_arr, :2]
    arrival = math.atan2(chord[1], chord[0]) if np.hypot(*chord) > 1e-9 else float(current[2])
    tol = cfg.arrival_heading_tolerance_rad
    # The turn must keep clearance_m, or at least not come closer than the goal pose itself.
    turn_required = min(near.required, c_goal)
    if not committed and all(turn_in_place_free(near, goal_xy, arrival + d, goal[2],
                                                turn_required) for d in (-tol, 0.0, tol)):
        return Approach(None, -1, "turn in place at the goal is free")
    field = with_goal(approach_field(costmap, goal_xy, cfg.search_radius_m + reach
                                     + 2 * costmap.resolution, robot, cfg, allow_unknown), goal)

    # Join targets: the current pose (cost 0) and path poses within the searched square.
    seg = np.hypot(*np.diff(path_poses[:, :2], axis=0).T)
    arclength = np.concatenate([[0.0], np.cumsum(seg)])
    half = cfg.search_radius_m
    inside = np.all(np.abs(path_poses[:, :2] - goal_xy) <= half, axis=1)
    inside[: max(int(first_join_index), 0)] = False
    tangents = np.empty(len(path_poses))
    if len(path_poses) >= 2:
        d = np.diff(path_poses[:, :2], axis=0)
        tangents[:-1] = np.arctan2(d[:, 1], d[:, 0])
        tangents[-1] = tangents[-2]
    else:
        tangents[:] = current[2]
    idx = np.flatnonzero(inside)
    # Thin the path targets to about one per lattice cell (the join tolerance covers the gaps).
    stride = max(1, int(round(cfg.xy_resolution_m / max(float(np.median(seg)) if len(seg) else
                                                         1.0, 1e-9))))
    idx = idx[::stride] if len(idx) else idx
    tgt_world = [np.column_stack([path_poses[idx, :2], tangents[idx]])] if len(idx) else []
    tgt_cost = [arclength[idx]] if len(idx) else []
    tgt_kind = [idx]  # path index, -1 = current pose
    if np.all(np.abs(current[:2] - goal_xy) <= half):
        tgt_world.append(current[None])
        tgt_cost.append(np.zeros(1))
        tgt_kind.append(np.array([-1]))
    if not tgt_world:
        return Approach(None, -1, "no join pose within search_radius_m of the goal")
    targets_w = np.concatenate(tgt_world)
    costs = np.concatenate(tgt_cost)
    kinds = np.concatenate(tgt_kind)
    costs = costs - costs.min()
    manoeuvre, tgt, expansions, status = search_manoeuvre(field, cfg, goal, targets_w, costs,
                                                          spacing_m)
    if manoeuvre is None:
        why = "budget max_expansions exhausted" if status == 0 else "no collision-free manoeuvre"
        return Approach(None, -1, f"approach search failed ({why}, {expansions} expansions)",
                        int(expansions))
    kind = int(kinds[tgt])
    if kind < 0:
        head = current[None].copy()
    else:
        head = np.column_stack([path_poses[: kind + 1, :2], path_poses[: kind + 1, 2]])
        head[-1, 2] = tangents[kind]
    rot_step = field.sample_step / field.reach
    link = _link_poses(targets_w[tgt], manoeuvre[0], bool(cfg.reverse), spacing_m, rot_step)
    poses = _drop_repeats(np.concatenate([head, link, manoeuvre]))
    poses[:, 2] = wrap_angle(poses[:, 2])
    joined = "the current pose" if kind < 0 else f"path pose {kind}"
    return Approach(poses, len(head) - 1, f"heading-aware approach from {joined} "
                                          f"({expansions} expansions)", int(expansions))
