"""Feasibility proofs of narrow scenarios: a search over drivable motions of the exact footprint.

A proof is a path of the chair from a start pose to a goal pose made of in-place rotations and
straight drives (forward or reverse), every pose of it keeping at least ``margin`` between the
exact footprint rectangle and every occupied cell square (cells off the map count as occupied).
A differential-drive chair that turns in place drives such a path as it is.

The search is A* on a state lattice: positions are the map's cell centres, headings the
directions of the primitive integer vectors (dx, dy) with max(|dx|, |dy|) <= ``max_step``
(``max_step = 3``: 32 headings, 0, 18.4, 26.6, 33.7, 45 degrees, ... ), so a straight drive of
one vector along its own heading lands exactly on the lattice. Edges: drive one vector forward
or backward, rotate to a neighbouring heading. The start rotates in place from its own heading
to the lattice headings beside it; the goal is reached from the lattice headings beside its
heading by a rotation in place.

Between samples: each edge is checked at poses no footprint point moves more than
``sample_step`` between, each against ``margin + sample_step / 2``, so every pose of the
continuous motion keeps ``margin`` (a point between two samples is within half a step of one).

When the open set runs empty the goal is unreachable on this lattice: the scenario is labelled
infeasible (``status="infeasible"``). That is a proof only relative to the lattice; the tests
check it against geometric truths (a passage narrower than the footprint's width plus twice the
margin cannot be driven through). A search that exhausts its budget says ``"unknown"``.
"""

from __future__ import annotations

import heapq
import math
from typing import NamedTuple

import numba
import numpy as np
from scipy import ndimage

from jaxwheel import numba_cache  # noqa: F401  (kernels cached by source tree)
from jaxwheel.maps.grid import OccupancyGrid

FEASIBLE, INFEASIBLE, UNKNOWN = "feasible", "infeasible", "unknown"
_STATUS = {1: FEASIBLE, 2: INFEASIBLE, 0: UNKNOWN}


class Proof(NamedTuple):
    """The outcome of :func:`prove`: ``status`` (feasible / infeasible / unknown), the path's
    straight-drive length (m) and in-place turning (rad), the path's poses (N, 3) (empty unless
    feasible) and the number of lattice states expanded."""

    status: str
    path_length_m: float
    rotation_rad: float
    poses: np.ndarray
    expansions: int

    @property
    def feasible(self) -> bool:
        return self.status == FEASIBLE


def lattice_directions(max_step: int) -> np.ndarray:
    """(K, 2) integer (dx, dy) vectors, gcd 1, max(|dx|, |dy|) <= max_step, by angle from 0."""
    out = [(dx, dy) for dx in range(-max_step, max_step + 1)
           for dy in range(-max_step, max_step + 1)
           if (dx, dy) != (0, 0) and math.gcd(dx, dy) == 1]
    out.sort(key=lambda d: math.atan2(d[1], d[0]) % (2 * math.pi))
    return np.array(out, dtype=np.int64)


# ----------------------------------------------------------------------------- compiled core


@numba.njit(cache=True, nogil=True)
def _rect_square_distance(cx, cy, c, s, hl, hw, qx, qy, half):  # pragma: no cover - compiled
    """Exact distance between a rectangle (centre, axis (c, s), half sizes) and an axis-aligned
    square (centre, half side); 0 when they overlap (separating axes, then vertex distances)."""
    dx, dy = qx - cx, qy - cy
    ext_x = hl * abs(c) + hw * abs(s)
    ext_y = hl * abs(s) + hw * abs(c)
    u, v = c * dx + s * dy, -s * dx + c * dy
    on_axis = half * (abs(c) + abs(s))
    if not (abs(dx) > ext_x + half or abs(dy) > ext_y + half
            or abs(u) > hl + on_axis or abs(v) > hw + on_axis):
        return 0.0
    best = np.inf
    for sx in (-half, half):
        for sy in (-half, half):
            pu, pv = c * (dx + sx) + s * (dy + sy), -s * (dx + sx) + c * (dy + sy)
            best = min(best, math.hypot(max(abs(pu) - hl, 0.0), max(abs(pv) - hw, 0.0)))
    for su in (-hl, hl):
        for sv in (-hw, hw):
            px, py = c * su - s * sv - dx, s * su + c * sv - dy
            best = min(best, math.hypot(max(abs(px) - half, 0.0), max(abs(py) - half, 0.0)))
    return best


@numba.njit(cache=True, nogil=True)
def _clear(occ, lower, res, rect, x, y, th, need):  # pragma: no cover - compiled
    """Whether the footprint at grid-frame pose (x, y, th) keeps ``need`` from every occupied
    square and from the map's border. ``lower`` (H, W): a lower bound of each cell centre's
    distance to the obstacles, for a quick accept far from everything."""
    h, w = occ.shape
    r, q = int(math.floor(y / res)), int(math.floor(x / res))
    if r < 0 or q < 0 or r >= h or q >= w:
        return False
    reach = max(math.hypot(rect[0], rect[2]), math.hypot(rect[1], rect[2]))
    if lower[r, q] - res * math.sqrt(0.5) - reach >= need:
        return True
    c, s = math.cos(th), math.sin(th)
    hl, hw = 0.5 * (rect[1] - rect[0]), rect[2]
    cx, cy = x + c * 0.5 * (rect[0] + rect[1]), y + s * 0.5 * (rect[0] + rect[1])
    for su in (-hl, hl):  # the border: every corner keeps ``need`` from it
        for sv in (-hw, hw):
            px, py = cx + c * su - s * sv, cy + s * su + c * sv
            if min(px, w * res - px, py, h * res - py) < need:
                return False
    ext = hl * abs(c) + hw * abs(s) + need, hl * abs(s) + hw * abs(c) + need
    half = 0.5 * res
    for row in range(max(int(math.floor((cy - ext[1]) / res)), 0),
                     min(int(math.floor((cy + ext[1]) / res)), h - 1) + 1):
        for col in range(max(int(math.floor((cx - ext[0]) / res)), 0),
                         min(int(math.floor((cx + ext[0]) / res)), w - 1) + 1):
            if occ[row, col] and _rect_square_distance(
                    cx, cy, c, s, hl, hw, (col + 0.5) * res, (row + 0.5) * res, half) < need:
                return False
    return True


@numba.njit(cache=True, nogil=True)
def _sweep_clear(occ, lower, res, rect, x0, y0, th0, x1, y1, th1, step, need):  # pragma: no cover
    """Whether every sample of the straight drive or in-place turn from pose 0 to pose 1
    (pose 0 excluded) keeps ``need``; samples move no footprint point more than ``step``."""
    reach = max(math.hypot(rect[0], rect[2]), math.hypot(rect[1], rect[2]))
    motion = math.hypot(x1 - x0, y1 - y0) + reach * abs(th1 - th0)
    n = max(1, int(math.ceil(motion / step)))
    for i in range(1, n + 1):
        t = i / n
        if not _clear(occ, lower, res, rect, x0 + t * (x1 - x0), y0 + t * (y1 - y0),
                      th0 + t * (th1 - th0), need):
            return False
    return True


@numba.njit(cache=True, nogil=True)
def _geodesic(passable, res, goal_r, goal_c):  # pragma: no cover - compiled
    """8-connected grid distance (m) from the goal cell over ``passable`` cells (inf elsewhere)."""
    h, w = passable.shape
    dist = np.full((h, w), np.inf)
    dist[goal_r, goal_c] = 0.0
    heap = [(0.0, goal_r * w + goal_c)]
    while heap:
        d, idx = heapq.heappop(heap)
        r, c = idx // w, idx % w
        if d > dist[r, c]:
            continue
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                rr, cc = r + dr, c + dc
                if (dr == 0 and dc == 0) or rr < 0 or cc < 0 or rr >= h or cc >= w:
                    continue
                if not passable[rr, cc]:
                    continue
                nd = d + res * math.hypot(dr, dc)
                if nd < dist[rr, cc]:
                    dist[rr, cc] = nd
                    heapq.heappush(heap, (nd, rr * w + cc))
    return dist


@numba.njit(cache=True, nogil=True)
def _search(occ, lower, heur, res, rect, dirs, angles, start, goal, start_ks, goal_ks, step, need,
            rotation_cost, weight, max_expansions):  # pragma: no cover - compiled
    """A* over (heading, row, col). Returns (status 1 found / 2 exhausted / 0 budget, the final
    state, parents, expansions). State -1 is the start pose; parents[s] = -1 means from it."""
    h, w = occ.shape
    k_n = dirs.shape[0]
    n_states = k_n * h * w
    g = np.full(n_states, np.inf)
    parent = np.full(n_states, -2, dtype=np.int64)
    closed = np.zeros(n_states, dtype=np.bool_)
    node_ok = np.zeros(n_states, dtype=np.int8)  # 0 unknown, 1 free, 2 blocked
    fwd_ok = np.zeros(n_states, dtype=np.int8)  # drive one vector forward from the state
    rot_ok = np.zeros(n_states, dtype=np.int8)  # rotate from heading k to k + 1
    heap = [(0.0, 0)]
    heap.pop()
    two_pi = 2.0 * math.pi
    sr, sc = int(start[1] // res), int(start[0] // res)
    gr, gc = int(goal[1] // res), int(goal[0] // res)

    def pose(state):
        k = state // (h * w)
        rc = state % (h * w)
        return (rc % w + 0.5) * res, (rc // w + 0.5) * res, angles[k]

    def free(state):
        if node_ok[state] == 0:
            x, y, th = pose(state)
            node_ok[state] = 1 if _clear(occ, lower, res, rect, x, y, th, need) else 2
        return node_ok[state] == 1

    def push(state, cost, par):
        rc = state % (h * w)
        hv = heur[rc // w, rc % w]
        if cost < g[state] and hv < np.inf:
            g[state] = cost
            parent[state] = par
            heapq.heappush(heap, (cost + weight * hv, state))

    def turn(a, b):  # signed short-way angle from a to b
        return (b - a + math.pi) % two_pi - math.pi

    # Start: rotate in place to the lattice headings beside the start heading.
    for k in start_ks:
        d = turn(start[2], angles[k])
        state = (k * h + sr) * w + sc
        if free(state) and _sweep_clear(occ, lower, res, rect, start[0], start[1], start[2],
                                        start[0], start[1], start[2] + d, step, need):
            push(state, rotation_cost * abs(d), -1)
    expansions = 0
    while heap:
        f, s = heapq.heappop(heap)
        if closed[s]:
            continue
        closed[s] = True
        expansions += 1
        if expansions > max_expansions:
            return 0, -1, parent, expansions
        k = s // (h * w)
        rc = s % (h * w)
        r, c = rc // w, rc % w
        x, y, th = pose(s)
        if r == gr and c == gc and (k == goal_ks[0] or k == goal_ks[1]):
            d = turn(th, goal[2])
            if _sweep_clear(occ, lower, res, rect, x, y, th, x, y,
                                                        th + d, step, need):
                return 1, s, parent, expansions
        gs = g[s]
        # Drives: one lattice vector forward, or backward (the same poses as the forward
        # drive from the state behind, whose check is shared).
        for sign in (1, -1):
            rr, cc = r + sign * dirs[k, 1], c + sign * dirs[k, 0]
            if rr < 0 or cc < 0 or rr >= h or cc >= w:
                continue
            t = (k * h + rr) * w + cc
            if closed[t] or not free(t):
                continue
            e = s if sign == 1 else t
            if fwd_ok[e] == 0:
                ex, ey, eth = pose(e)
                fwd_ok[e] = 1 if _sweep_clear(occ, lower, res, rect, ex, ey, eth,
                                              ex + dirs[k, 0] * res, ey + dirs[k, 1] * res, eth,
                                              step, need) else 2
            if fwd_ok[e] == 1:
                push(t, gs + res * math.hypot(dirs[k, 0], dirs[k, 1]), s)
        # Rotations to the neighbouring headings (k -> k + 1 checked from k's state).
        for dk in (1, -1):
            k2 = (k + dk) % k_n
            t = (k2 * h + r) * w + c
            if closed[t] or not free(t):
                continue
            e = s if dk == 1 else t
            if rot_ok[e] == 0:
                ex, ey, eth = pose(e)
                rot_ok[e] = 1 if _sweep_clear(occ, lower, res, rect, ex, ey, eth, ex, ey,
                                              eth + turn(eth, angles[(e // (h * w) + 1) % k_n]),
                                              step, need) else 2
            if rot_ok[e] == 1:
                push(t, gs + rotation_cost * abs(turn(angles[k], angles[k2])), s)
    return 2, -1, parent, expansions


# ----------------------------------------------------------------------------- public API


def _beside(angles: np.ndarray, theta: float) -> np.ndarray:
    """The two lattice headings on either side of ``theta`` (both the same when it is one)."""
    a = np.mod(angles, 2 * np.pi)
    t = theta % (2 * np.pi)
    order = np.argsort(a)
    i = int(np.searchsorted(a[order], t, side="right")) - 1  # last heading <= t (-1: wraps)
    lo = int(order[i % len(order)])
    exact = abs((t - a[lo] + np.pi) % (2 * np.pi) - np.pi) < 1e-9
    hi = lo if exact else int(order[(i + 1) % len(order)])
    return np.array([lo, hi], dtype=np.int64)


def _path(final: int, parent: np.ndarray, shape: tuple[int, int], res: float,
          angles: np.ndarray, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """The proof's poses in the grid frame: start, lattice states, goal."""
    h, w = shape
    states = []
    s = final
    while s >= 0:
        states.append(s)
        s = int(parent[s])
    states.reverse()
    k, rc = np.divmod(np.array(states), h * w)
    r, c = np.divmod(rc, w)
    lattice = np.stack([(c + 0.5) * res, (r + 0.5) * res, angles[k]], -1)
    return np.concatenate([start[None], lattice, goal[None]])


def _grid_arrays(grid: OccupancyGrid):
    """Obstacle mask, a lower and an upper bound of each cell centre's distance (m) to the
    obstacles (centre-to-centre distance minus half a cell diagonal / half a cell)."""
    occ = grid.occupied_mask(50, unknown_is_occupied=True)
    if not occ.any():
        far = np.full(occ.shape, 1e9)
        return occ, far, far
    edt = ndimage.distance_transform_edt(~occ) * grid.resolution
    return occ, edt - math.sqrt(0.5) * grid.resolution, edt - 0.5 * grid.resolution


def pose_clear(grid: OccupancyGrid, pose, rect: tuple[float, float, float], need: float) -> bool:
    """Whether the exact footprint at a world pose keeps ``need`` (m) from every occupied or
    unknown cell and from the map's border."""
    occ, lower, _ = _grid_arrays(grid)
    ox, oy, _ = grid.origin
    x, y, th = (float(v) for v in pose)
    return bool(_clear(occ, lower, float(grid.resolution), np.asarray(rect, dtype=np.float64),
                       x - ox, y - oy, th, float(need)))


def prove(grid: OccupancyGrid, start, goal, rect: tuple[float, float, float], margin: float,
          max_step: int = 3, sample_step: float = 0.01, rotation_cost: float = 0.1,
          weight: float = 1.0, max_expansions: int = 3_000_000) -> Proof:
    """Search a drivable path of the footprint ``rect`` = (x_min, x_max, half_width) about the
    rotation centre from ``start`` to ``goal`` (world poses whose positions are cell centres)
    keeping ``margin`` (m) from every occupied cell (unknown cells count as occupied).

    ``weight`` > 1 inflates the heuristic (faster, the path no longer the lattice's shortest);
    ``rotation_cost``: m of path cost per radian turned in place."""
    ox, oy, yaw = grid.origin
    if abs(yaw) > 1e-12:
        raise ValueError("prove: maps with a rotated origin are not supported")
    res = float(grid.resolution)
    occ, lower, upper = _grid_arrays(grid)
    to_grid = np.array([ox, oy, 0.0])
    s = np.asarray(start, dtype=np.float64) - to_grid
    gl = np.asarray(goal, dtype=np.float64) - to_grid
    for name, p in (("start", s), ("goal", gl)):
        frac = p[:2] / res - 0.5
        if np.any(np.abs(frac - np.round(frac)) > 1e-6):
            raise ValueError(f"prove: the {name} position {p[:2] + to_grid[:2]} is not a cell "
                             "centre")
    # The rotation centre keeps min(-x_min, half_width) + margin from every obstacle.
    need = margin + 0.5 * sample_step
    passable = upper >= min(-rect[0], rect[2]) + margin - 1e-9
    gr, gc = int(gl[1] // res), int(gl[0] // res)
    heur = _geodesic(passable, res, gr, gc)
    dirs = lattice_directions(max_step)
    angles = np.arctan2(dirs[:, 1], dirs[:, 0]).astype(np.float64)
    status, final, parent, expansions = _search(
        occ, lower, heur, res, np.asarray(rect, dtype=np.float64), dirs, angles, s, gl,
        _beside(angles, s[2]), _beside(angles, gl[2]), float(sample_step), float(need), float(rotation_cost), float(weight),
        int(max_expansions))
    if status != 1:
        return Proof(_STATUS[int(status)], float("nan"), float("nan"), np.zeros((0, 3)),
                     int(expansions))
    poses = _path(int(final), parent, occ.shape, res, angles, s, gl)
    poses[:, :2] += to_grid[:2]
    steps = np.diff(poses, axis=0)
    length = float(np.hypot(steps[:, 0], steps[:, 1]).sum())
    turned = float(np.abs((steps[:, 2] + np.pi) % (2 * np.pi) - np.pi).sum())
    return Proof(FEASIBLE, length, turned, poses, int(expansions))
