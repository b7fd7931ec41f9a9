"""The horizon reference: N + 1 poses along the global path at a nominal speed.

Built per control cycle in numpy (outside jit: it depends on the path length M, and costs a few
tens of microseconds). The reference starts at the projection of the robot onto the path, moves
along it at ``nominal_speed`` and slows down near the goal like a constant deceleration
(speed = sqrt(2 a d) at remaining distance d, so it stops exactly at the goal). Headings follow the
path and, within ``heading_blend_distance`` of the goal, blend into the goal heading so the chair
arrives facing the way the user asked (the paper's "directional movement"). With
``goal_heading=False`` the headings follow the path up to the goal (the last pose takes the
heading of the path's last segment) and the controller turns to the goal heading in place once it
is there (``ControllerConfig.turn_at_goal``): a unicycle that turns on the way in ends up beside
the goal and cannot remove that sideways offset.

Manoeuvre paths (the planner's heading-aware final approach, jaxwheel.planning.approach): path
poses are chair poses, so a segment whose direction of travel is opposite the heading at its
start is driven in *reverse*, and a zero-length segment with a heading change is an *in-place
rotation*. A path with either is followed by :func:`manoeuvre_reference` instead: headings are
the path's own (no goal blend, the path already arrives with the goal heading), the reference
moves along a progress coordinate whose segment length is the time to drive it at cruise
(``max(length / speed, |dtheta| / turn_rate)`` x nominal speed, with ``reverse_speed`` backwards)
and it stops (brakes at ``goal_decel`` and starts again at the same rate) at every change between
forward, reverse and rotation, as well as at the goal. The projection of the chair onto such a
path weighs the heading error too (``nominal_speed / turn_rate`` metres per radian) so an
in-place rotation advances. Plain A* paths (tangent headings) take the original code path,
unchanged.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numba
import numpy as np

from jaxwheel import numba_cache  # noqa: F401  (kernels cached by source tree)
from jaxwheel.angles import wrap
from jaxwheel.control.curve_speed import capped_progress


class Reference(NamedTuple):
    poses: np.ndarray  # (N + 1, 3) reference poses, k = 0 is the projection of the robot
    remaining: float  # path length (m) from the projection to the goal
    lateral_error: float  # distance (m) from the robot to the path
    segment: int  # index of the path segment the robot projects onto


def _clean_path(path: np.ndarray, pose: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """(M, 3) path that ends at the goal and has at least two poses."""
    path = np.asarray(path, dtype=float).reshape(-1, 3)
    goal = np.asarray(goal, dtype=float)
    if len(path) == 0:
        path = np.array([pose, goal], dtype=float)
    elif np.hypot(*(path[-1, :2] - goal[:2])) > 1e-6 or len(path) == 1:
        path = np.vstack([path, goal])
    path = path.copy()
    path[-1, 2] = goal[2]
    return path


def remaining_profile(d0: float, times: np.ndarray, speed: float, decel: float) -> np.ndarray:
    """Remaining distance at ``times`` when cruising at ``speed`` and stopping at constant decel.

    d(t) = d0 - speed t until d reaches d1 = speed^2 / (2 decel), then (sqrt(d1) - sqrt(decel/2)
    (t - t1))^2, whose speed is sqrt(2 decel d): continuous, and zero exactly at the goal.
    """
    d1 = min(d0, speed * speed / (2.0 * decel))
    t1 = (d0 - d1) / speed
    cruise = d0 - speed * times
    root = np.maximum(np.sqrt(d1) - np.sqrt(0.5 * decel) * (times - t1), 0.0)
    return np.where(times < t1, cruise, root * root)


# Motion classes of path segments (see segment_motions).
FORWARD, REVERSE, ROTATE = 0, 1, 2
# A segment shorter than this (m) is a pure in-place rotation (the planner writes such poses
# at exactly equal positions; this only absorbs float rounding).
_SAME_POSITION_M = 1e-9
# Reference integration sub-steps per horizon step (stops and speed ramps are resolved at dt/n).
_SUBSTEPS = 10


def segment_motions(path: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per segment of a path of chair poses (M, 3): length (m), heading change (rad) and motion
    class: ROTATE (no translation), REVERSE (travel opposite the heading at the segment's start)
    or FORWARD."""
    path = np.asarray(path, dtype=float)
    d = np.diff(path[:, :2], axis=0)
    length = np.hypot(d[:, 0], d[:, 1])
    dtheta = wrap(np.diff(path[:, 2]))
    travel = np.arctan2(d[:, 1], d[:, 0])
    backwards = np.cos(travel - path[:-1, 2]) < 0.0
    kind = np.where(length <= _SAME_POSITION_M, ROTATE, np.where(backwards, REVERSE, FORWARD))
    return length, dtheta, kind


def is_manoeuvre(path: np.ndarray) -> bool:
    """Whether a path of chair poses has reverse segments or in-place rotations."""
    path = np.asarray(path, dtype=float).reshape(-1, 3)
    if len(path) < 2:
        return False
    length, dtheta, kind = segment_motions(path)
    moving = (length > _SAME_POSITION_M) | (np.abs(dtheta) > 0)
    return bool(np.any(kind[moving] != FORWARD))


class _PoseSegments(NamedTuple):
    """The segments of a pose polyline as :func:`_project_pose` needs them (pose-independent)."""

    start: np.ndarray  # (M - 1, 3) segment start poses
    delta_xy: np.ndarray  # (M - 1, 2)
    length2: np.ndarray  # (M - 1,) squared lengths
    dtheta: np.ndarray  # (M - 1,) wrapped heading changes
    rotation: np.ndarray  # (M - 1,) bool: an in-place rotation


def _pose_segments(path: np.ndarray) -> _PoseSegments:
    a, b = path[:-1], path[1:]
    ab = b[:, :2] - a[:, :2]
    len2 = np.einsum("ij,ij->i", ab, ab)
    return _PoseSegments(start=a, delta_xy=ab, length2=len2, dtheta=wrap(b[:, 2] - a[:, 2]),
                         rotation=len2 <= _SAME_POSITION_M**2)


def drop_start_wiggle(path: np.ndarray, max_m: float, max_rad: float) -> np.ndarray | None:
    """A manoeuvre path whose reverse segments and in-place turns all lie within ``max_m``
    metres (and ``max_rad`` of turning) of its start, from just after them: a forward path.
    None: the path is a real manoeuvre. Replans mid-route start with such a few-centimetre
    back-and-forth at the chair (paper_corridor: 6 cm back, 0.04 rad; issue 24), and a
    manoeuvre is followed unsmoothed, corner by corner, at the w limit."""
    length, dtheta, kind = segment_motions(path)
    moving = (length > _SAME_POSITION_M) | (np.abs(dtheta) > 0)
    odd = np.flatnonzero(moving & (kind != FORWARD))
    if not len(odd):
        return None
    last = int(odd[-1])
    if (last + 2 >= len(path) or float(np.sum(length[:last + 1])) > max_m
            or float(np.sum(np.abs(dtheta[:last + 1]))) > max_rad):
        return None
    return path[last + 1:]


def _project_pose(path: np.ndarray | _PoseSegments, pose: np.ndarray, metres_per_rad: float):
    """Closest point of a pose polyline (or its :func:`_pose_segments`) to a pose, weighing
    heading error: (segment, fraction, distance in position)."""
    seg = path if isinstance(path, _PoseSegments) else _pose_segments(path)
    a, ab, dth = seg.start, seg.delta_xy, seg.dtheta
    t_xy = np.einsum("ij,ij->i", pose[:2] - a[:, :2], ab) / np.maximum(seg.length2, 1e-18)
    # On an in-place rotation the fraction comes from the heading.
    t_rot = wrap(pose[2] - a[:, 2]) / np.where(np.abs(dth) > 0, dth, 1.0)
    t = np.clip(np.where(seg.rotation, t_rot, t_xy), 0.0, 1.0)
    closest = a[:, :2] + t[:, None] * ab
    dist = np.hypot(*(closest - pose[:2]).T)
    heading = a[:, 2] + t * dth
    cost = np.hypot(dist, metres_per_rad * wrap(pose[2] - heading))
    i = int(np.argmin(cost))
    return i, float(t[i]), float(dist[i])


class ManoeuvrePath(NamedTuple):
    """The pose-independent part of :func:`manoeuvre_reference` for one path and set of speeds
    (:func:`prepare_manoeuvre`): its Python folding loop and segment timing cost ~25 % of the
    controller stage when redone every cycle (paper_corridor, cProfile)."""

    poses: np.ndarray  # (M', 3) the path after folding short and successive in-place turns
    segments: _PoseSegments | None  # None: nothing left to drive (hold the last pose)
    progress: np.ndarray  # (M' - 1,) progress metres of each segment
    s_vertex: np.ndarray  # (M',) progress at each pose
    stops: np.ndarray  # progress of every stop (motion class changes, then the goal)
    unwrapped_heading: np.ndarray  # (M',)
    nominal_speed: float
    metres_per_rad: float


def _fold_turns(path: np.ndarray, min_stop_turn: float) -> np.ndarray:
    """``path`` without the in-place turns :func:`manoeuvre_reference` folds (its docstring)."""
    length, dtheta, kind = segment_motions(path)
    keep = (length > _SAME_POSITION_M) | (np.abs(dtheta) > 1e-12)
    # A short in-place turn followed by a translation (<= min_stop_turn in total; the planner's
    # junctions make such turns) is folded into that translation: the MPC turns that much on
    # the move, where a separate turn would stop the reference twice.
    i = 0
    while i < len(kind):
        j = i
        while j < len(kind) and kind[j] == ROTATE:
            j += 1
        turn = abs(float(np.sum(dtheta[i:j])))
        if j > i and j < len(kind) and turn <= min_stop_turn:
            keep[i:j] = False  # vertices i+1..j go (keep[k] is vertex k+1): i links to j+1
        elif j > i + 1 and turn < math.pi:
            # Successive in-place turns become one by their net angle (the planner's lattice
            # can turn one way and back, -2.95 -> -3.11 -> -2.63 rad: a reference that turns
            # back and forth within the horizon stalled the chair in turtlebot3_world). The
            # run sweeps every heading between its ends, so the direct turn is collision-free.
            keep[i:j - 1] = False  # vertices i+1..j-1 go: i links to j
        i = max(j, i + 1)
    return path if np.all(keep) else np.concatenate([path[:1], path[1:][keep]])


def prepare_manoeuvre(path: np.ndarray, nominal_speed: float, reverse_speed: float,
                      turn_rate: float, min_stop_turn: float = 0.15) -> ManoeuvrePath:
    """:class:`ManoeuvrePath` of a manoeuvre path (M, 3) (arguments of
    :func:`manoeuvre_reference`)."""
    path = _fold_turns(np.asarray(path, dtype=float), min_stop_turn)
    metres_per_rad = nominal_speed / turn_rate
    if len(path) < 2:
        empty = np.zeros(0)
        return ManoeuvrePath(path, None, empty, np.zeros(1), empty, path[:, 2].copy(),
                             nominal_speed, metres_per_rad)
    length, dtheta, kind = segment_motions(path)
    speed = np.where(kind == REVERSE, reverse_speed, nominal_speed)
    progress = nominal_speed * np.maximum(length / speed, np.abs(dtheta) / turn_rate)
    s_vertex = np.concatenate([[0.0], np.cumsum(progress)])
    # Stops: where the motion class changes, and the goal.
    change = np.flatnonzero(kind[1:] != kind[:-1]) + 1
    stops = np.concatenate([s_vertex[change], [float(s_vertex[-1])]])
    return ManoeuvrePath(path, _pose_segments(path), progress, s_vertex, stops,
                         np.unwrap(path[:, 2]), nominal_speed, metres_per_rad)


def manoeuvre_reference(
    path: np.ndarray | ManoeuvrePath,
    pose: np.ndarray,
    horizon: int,
    dt: float,
    nominal_speed: float,
    goal_decel: float,
    reverse_speed: float,
    turn_rate: float,
    min_stop_turn: float = 0.15,
) -> Reference:
    """Reference along a manoeuvre path (M, 3) of chair poses (see the module docstring), or
    along its :func:`prepare_manoeuvre` (then the speeds and ``min_stop_turn`` are its own).

    ``remaining`` is in progress metres (cruise-time x nominal speed), so in-place rotations
    count as progress. ``min_stop_turn`` (rad): an in-place turn up to this size followed by a
    translation is folded into it and does not stop the reference (the MPC turns that much on
    the move; the planner's junctions produce such small turns).
    """
    m = path if isinstance(path, ManoeuvrePath) else prepare_manoeuvre(
        path, nominal_speed, reverse_speed, turn_rate, min_stop_turn)
    path, nominal_speed = m.poses, m.nominal_speed
    if m.segments is None:  # nothing left to drive: hold the goal
        return Reference(poses=np.broadcast_to(path[-1], (horizon + 1, 3)).copy(),
                         remaining=0.0, lateral_error=float(np.hypot(*(pose[:2] - path[-1, :2]))),
                         segment=0)
    s_vertex, stops = m.s_vertex, m.stops
    total = float(s_vertex[-1])
    seg, frac, lateral = _project_pose(m.segments, pose, m.metres_per_rad)
    s0 = float(s_vertex[seg] + frac * m.progress[seg])
    out = _progress_profile(s0, stops, total, horizon, dt, nominal_speed, goal_decel)
    x = np.interp(out, s_vertex, path[:, 0])
    y = np.interp(out, s_vertex, path[:, 1])
    heading = wrap(np.interp(out, s_vertex, m.unwrapped_heading))
    poses = np.empty((horizon + 1, 3))
    poses[:, 0], poses[:, 1], poses[:, 2] = x, y, heading
    return Reference(poses=poses, remaining=max(total - s0, 0.0), lateral_error=lateral,
                     segment=seg)


def _progress_profile(s0: float, stops: np.ndarray, total: float, horizon: int, dt: float,
                      nominal_speed: float, goal_decel: float) -> np.ndarray:
    """Progress at the horizon's steps from ``s0``: cruise, braking to rest at every stop."""
    prev = stops[stops <= s0 + 1e-12]
    s_prev = float(prev[-1]) if len(prev) else -np.inf
    upcoming = stops[stops > s0 + 1e-12]
    if len(upcoming) == 0:
        upcoming = np.array([total])
    a = goal_decel
    v = min(nominal_speed, math.sqrt(2 * a * max(float(upcoming[0]) - s0, 0.0)),
            math.sqrt(2 * a * max(s0 - s_prev, 0.0)) if np.isfinite(s_prev) else np.inf)
    return _integrate_progress(float(s0), float(v), np.ascontiguousarray(upcoming, np.float64),
                               int(horizon), dt / _SUBSTEPS, _SUBSTEPS, float(nominal_speed),
                               float(a))


# Compiled (or loaded from numba's cache) when this module is imported, not at the first
# manoeuvre: on the bridge that first call ran on the control thread and took 765 ms.
@numba.njit("float64[::1](float64, float64, float64[::1], int64, float64, int64, float64, float64)",
            cache=True, nogil=True)
def _integrate_progress(s, v, upcoming, horizon, h, substeps, nominal_speed, a):
    """The reference's progress integrated at ``h`` (``substeps`` per horizon step) from
    ``s`` at speed ``v``: accelerate at ``a`` up to ``nominal_speed`` or the speed that still
    stops at the next of ``upcoming``, rest there, go on (compiled: this Python loop was ~5 ms
    of a manoeuvre cycle on the loaded host; the same float operations in the same order)."""
    out = np.empty(horizon + 1)
    out[0] = s
    j = 0
    for k in range(1, horizon + 1):
        for _ in range(substeps):
            if j >= upcoming.shape[0]:
                break
            target = upcoming[j]
            cap = min(nominal_speed, math.sqrt(2 * a * max(target - s, 0.0)))
            v = min(v + a * h, cap)
            s = min(s + v * h, target)
            if s >= target - 1e-12:
                s, v = target, 0.0
                j += 1
        out[k] = s
    return out


class PreparedPath(NamedTuple):
    """What the reference needs of a path that does not depend on the robot's pose
    (:func:`prepare_path`): computed once per path and goal instead of once per control cycle
    (the controller caches it; ~0.1 ms per cycle on a 300-pose path, measured)."""

    poses: np.ndarray  # (M, 3) cleaned path: ends at the goal (see _clean_path)
    manoeuvre: bool  # reverse segments or in-place rotations (is_manoeuvre)
    # Segments as contiguous 1-D columns (M - 1,): numpy's per-call cost on a few hundred
    # numbers is what a projection is made of, and 1-D ufuncs are the cheapest calls.
    start_x: np.ndarray
    start_y: np.ndarray
    delta_x: np.ndarray
    delta_y: np.ndarray
    inv_length2: np.ndarray  # 1 / squared segment length (1e12 for a zero-length segment)
    arclength: np.ndarray  # (M,) arclength at each pose
    unwrapped_heading: np.ndarray  # (M,) np.unwrap of the headings
    # A manoeuvre's prepare_manoeuvre by (nominal, reverse speed, turn rate), filled by
    # build_reference on first use (a new dict per prepare_path; do not _replace the poses).
    manoeuvre_cache: dict


def smooth_path(poses: np.ndarray, sigma_m: float, start_heading: float | None = None
                ) -> np.ndarray:
    """A forward path's positions smoothed by a Gaussian of ``sigma_m`` metres of arclength
    (resampled every sigma/4, at most 5 cm), headings the smoothed tangents; the first and last
    positions and the last heading (the goal's) kept. Rounds the A* path's corners (straight
    stretches at grid angles) into turns of radius ~ sigma / corner angle.

    Heading-aware: the path is extended 3 sigma backwards by its mirror image about the line
    through the chair along ``start_heading`` (the chair's; None or more than 90 deg off the
    first segment: along the first segment) and forwards along its last segment before
    smoothing, so the smoothed path leaves the chair exactly along its heading (no turn on the
    spot to the planner's first segment: the A* path leaves the chair on paper_corridor at
    -0.8 to -0.97 rad, a straight extension still left the chair 0.3 rad off it; issue 24) and
    ends straight."""
    from scipy.ndimage import gaussian_filter1d

    seg = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    keep = np.concatenate([[True], seg > 1e-9])
    poses, seg = poses[keep], seg[seg > 1e-9]
    if len(poses) < 3:
        return poses
    s = np.concatenate([[0.0], np.cumsum(seg)])
    ds = min(0.05, sigma_m / 4.0)
    grid = np.linspace(0.0, s[-1], max(int(np.ceil(s[-1] / ds)) + 1, 2))
    xy = np.stack([np.interp(grid, s, poses[:, i]) for i in (0, 1)], axis=1)
    first = np.arctan2(*(xy[1] - xy[0])[::-1])
    back = first if start_heading is None or abs(wrap(start_heading - first)) > 0.5 * np.pi \
        else float(start_heading)
    last = np.arctan2(*(xy[-1] - xy[-2])[::-1])
    tail = ds * np.arange(int(np.ceil(3.0 * sigma_m / ds)), 0, -1)[:, None]
    # behind the start: the path mirrored about the line along ``back`` (its sideways offset
    # from that line is even in arclength), so the smoothed tangent at the chair is ``back``
    u = np.array([np.cos(back), np.sin(back)])
    mirror = np.arange(len(tail), 0, -1).clip(max=len(xy) - 1)
    head = xy[mirror] - 2.0 * grid[mirror][:, None] * u
    xy = np.concatenate([head, xy, xy[-1] + tail[::-1] * [np.cos(last), np.sin(last)]])
    xy = gaussian_filter1d(xy, sigma_m / ds, axis=0, mode="nearest")[len(tail):-len(tail)]
    # the chair's and the goal's positions exactly: the offsets the smoothing left at the two
    # ends, faded out by a smoothstep (no kink where the fade ends, issue 24) over 2 sigma from
    # the chair (a gentler turn from its heading onto the path) and sigma before the goal
    for end, dist, fade in ((0, grid, 2.0 * sigma_m), (-1, grid[-1] - grid, sigma_m)):
        x = np.clip(dist / fade, 0.0, 1.0)
        xy += (1.0 - x * x * (3.0 - 2.0 * x))[:, None] * (poses[end, :2] - xy[end])
    d = np.gradient(xy, axis=0)
    out = np.column_stack([xy, np.arctan2(d[:, 1], d[:, 0])])
    out[-1, 2] = poses[-1, 2]
    return out


def prepare_path(path: np.ndarray, pose: np.ndarray, goal: np.ndarray,
                 goal_heading: bool = True, smoothing_m: float = 0.0,
                 start_wiggle: tuple[float, float] = (0.0, 0.0)) -> PreparedPath:
    """The pose-independent part of :func:`build_reference` for ``path`` and ``goal`` (same
    arguments; ``pose`` is only used when ``path`` is empty: the path is then pose -> goal).
    ``smoothing_m`` > 0: a forward path is :func:`smooth_path`-ed first (manoeuvres never;
    ``start_wiggle`` = (max_m, max_rad) > 0: one that is a manoeuvre only by a
    :func:`drop_start_wiggle` at its start is followed forward from after it)."""
    poses = _clean_path(path, np.asarray(pose, dtype=float), goal)
    manoeuvre = is_manoeuvre(poses)
    if manoeuvre and smoothing_m > 0 and start_wiggle[0] > 0:
        forward = drop_start_wiggle(poses, *start_wiggle)
        if forward is not None:
            poses, manoeuvre = forward, False
    if not manoeuvre and smoothing_m > 0 and len(poses) > 2:
        near = np.hypot(*(np.asarray(pose[:2], float) - poses[0, :2])) <= smoothing_m
        poses = smooth_path(poses, smoothing_m, float(pose[2]) if near else None)
    if not manoeuvre and not goal_heading:
        last = poses[-1, :2] - poses[-2, :2]
        if np.hypot(*last) > 1e-3:
            poses[-1, 2] = np.arctan2(last[1], last[0])
        else:
            poses[-1, 2] = poses[-2, 2]
    start = poses[:-1, :2]
    delta = poses[1:, :2] - start
    length2 = np.einsum("ij,ij->i", delta, delta)
    arclength = np.concatenate([[0.0], np.cumsum(np.sqrt(length2))])
    return PreparedPath(
        poses=poses, manoeuvre=manoeuvre,
        start_x=np.ascontiguousarray(start[:, 0]), start_y=np.ascontiguousarray(start[:, 1]),
        delta_x=np.ascontiguousarray(delta[:, 0]), delta_y=np.ascontiguousarray(delta[:, 1]),
        inv_length2=1.0 / np.maximum(length2, 1e-12), arclength=arclength,
        unwrapped_heading=np.unwrap(poses[:, 2]), manoeuvre_cache={},
    )


def _project_prepared(path: PreparedPath, point: np.ndarray):
    """Closest point of the prepared path's polyline to ``point``: (segment index, fraction
    along it, distance)."""
    ax = float(point[0]) - path.start_x  # segment start -> point
    ay = float(point[1]) - path.start_y
    t = (ax * path.delta_x + ay * path.delta_y) * path.inv_length2
    t = np.minimum(np.maximum(t, 0.0), 1.0)
    ex = t * path.delta_x - ax  # point -> closest point
    ey = t * path.delta_y - ay
    dist2 = ex * ex + ey * ey
    i = int(np.argmin(dist2))
    return i, float(t[i]), math.sqrt(float(dist2[i]))


@functools.lru_cache(maxsize=16)
def _horizon_times(horizon: int, dt: float) -> np.ndarray:
    """dt * [0, 1, ..., horizon], read-only (cached: the same horizon every cycle)."""
    times = dt * np.arange(horizon + 1)
    times.flags.writeable = False
    return times


def build_reference(
    path: np.ndarray | PreparedPath,
    pose: np.ndarray,
    goal: np.ndarray,
    horizon: int,
    dt: float,
    nominal_speed: float,
    goal_decel: float,
    heading_blend_distance: float,
    goal_heading: bool = True,
    reverse_speed: float | None = None,
    turn_rate: float | None = None,
    curve_turn_rate: float = 0.0,
    curve_window_m: float = 0.4,
) -> Reference:
    """Reference poses (N + 1, 3) along ``path`` (M, 3) from the robot at ``pose`` to ``goal``.

    ``goal_heading=False``: path headings only (no blend into the goal heading).
    A manoeuvre path (:func:`is_manoeuvre`: reverse segments or in-place rotations) is followed
    by :func:`manoeuvre_reference` with its own headings; ``reverse_speed`` (m/s, default
    ``nominal_speed``) is the reference speed backwards and ``turn_rate`` (rad/s, default
    ``nominal_speed / heading_blend_distance``, the heading blend's own rate) the fastest heading
    change it asks for. Pass the robot's ``-v_min`` and ``w_max``.
    ``path`` may be a :func:`prepare_path` of the same path, goal and ``goal_heading`` (the
    same result, faster). ``curve_turn_rate`` > 0 (rad/s): on a forward path the reference
    slows where the path curves so it turns at most that fast
    (:func:`jaxwheel.control.curve_speed.capped_progress`, curvature over ``curve_window_m``).
    """
    pose = np.asarray(pose, dtype=float)
    if not isinstance(path, PreparedPath):
        path = prepare_path(path, pose, goal, goal_heading)
    if path.manoeuvre:
        rev = nominal_speed if reverse_speed is None else min(float(reverse_speed), nominal_speed)
        if turn_rate is None:
            turn_rate = (nominal_speed / heading_blend_distance if heading_blend_distance > 0
                         else nominal_speed)
        speeds = (float(nominal_speed), float(rev), float(turn_rate))
        prepared = path.manoeuvre_cache.get(speeds)
        if prepared is None:
            prepared = path.manoeuvre_cache[speeds] = prepare_manoeuvre(path.poses, *speeds)
        return manoeuvre_reference(prepared, pose, horizon, dt, nominal_speed, goal_decel, rev,
                                   float(turn_rate))
    seg, frac, lateral = _project_prepared(path, pose[:2])
    arclength = path.arclength
    total = arclength[-1]
    s0 = arclength[seg] + frac * (arclength[seg + 1] - arclength[seg])
    d0 = max(total - s0, 0.0)
    times = _horizon_times(horizon, dt)
    if curve_turn_rate > 0:
        s = capped_progress(arclength, path.unwrapped_heading, s0, times, nominal_speed,
                            goal_decel, curve_turn_rate, curve_window_m)
        remaining = total - s
    else:
        remaining = remaining_profile(d0, times, nominal_speed, goal_decel)
        s = np.minimum(np.maximum(total - remaining, 0.0), total)
    x = np.interp(s, arclength, path.poses[:, 0])
    y = np.interp(s, arclength, path.poses[:, 1])
    path_heading = wrap(np.interp(s, arclength, path.unwrapped_heading))
    if not goal_heading:
        blend = np.zeros_like(remaining)
    elif heading_blend_distance > 0:
        blend = np.clip(1.0 - remaining / heading_blend_distance, 0.0, 1.0)
    else:
        blend = (remaining <= 0.0).astype(float)
    heading = wrap(path_heading + blend * wrap(float(goal[2]) - path_heading))
    poses = np.empty((horizon + 1, 3))
    poses[:, 0], poses[:, 1], poses[:, 2] = x, y, heading
    return Reference(poses=poses, remaining=float(d0), lateral_error=lateral, segment=seg)
