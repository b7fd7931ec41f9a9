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
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Reference(NamedTuple):
    poses: np.ndarray  # (N + 1, 3) reference poses, k = 0 is the projection of the robot
    remaining: float  # path length (m) from the projection to the goal
    lateral_error: float  # distance (m) from the robot to the path
    segment: int  # index of the path segment the robot projects onto


def wrap(angle):
    """Wrap to (-pi, pi] (numpy)."""
    return angle - 2 * np.pi * np.ceil((angle - np.pi) / (2 * np.pi))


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


def project_onto_path(path_xy: np.ndarray, point: np.ndarray):
    """Closest point of the polyline: (segment index, fraction along it, distance, arclengths)."""
    a, b = path_xy[:-1], path_xy[1:]
    ab = b - a
    len2 = np.einsum("ij,ij->i", ab, ab)
    t = np.clip(np.einsum("ij,ij->i", point - a, ab) / np.maximum(len2, 1e-12), 0.0, 1.0)
    closest = a + t[:, None] * ab
    dist = np.hypot(*(closest - point).T)
    i = int(np.argmin(dist))
    seg_len = np.sqrt(len2)
    arclength = np.concatenate([[0.0], np.cumsum(seg_len)])
    return i, float(t[i]), float(dist[i]), arclength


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


def build_reference(
    path: np.ndarray,
    pose: np.ndarray,
    goal: np.ndarray,
    horizon: int,
    dt: float,
    nominal_speed: float,
    goal_decel: float,
    heading_blend_distance: float,
    goal_heading: bool = True,
) -> Reference:
    """Reference poses (N + 1, 3) along ``path`` (M, 3) from the robot at ``pose`` to ``goal``.

    ``goal_heading=False``: path headings only (no blend into the goal heading).
    """
    pose = np.asarray(pose, dtype=float)
    path = _clean_path(path, pose, goal)
    if not goal_heading:
        last = path[-1, :2] - path[-2, :2]
        if np.hypot(*last) > 1e-3:
            path[-1, 2] = np.arctan2(last[1], last[0])
        else:
            path[-1, 2] = path[-2, 2]
    seg, frac, lateral, arclength = project_onto_path(path[:, :2], pose[:2])
    total = arclength[-1]
    s0 = arclength[seg] + frac * (arclength[seg + 1] - arclength[seg])
    d0 = max(total - s0, 0.0)
    times = dt * np.arange(horizon + 1)
    remaining = remaining_profile(d0, times, nominal_speed, goal_decel)
    s = np.clip(total - remaining, 0.0, total)
    x = np.interp(s, arclength, path[:, 0])
    y = np.interp(s, arclength, path[:, 1])
    path_heading = wrap(np.interp(s, arclength, np.unwrap(path[:, 2])))
    if not goal_heading:
        blend = np.zeros_like(remaining)
    elif heading_blend_distance > 0:
        blend = np.clip(1.0 - remaining / heading_blend_distance, 0.0, 1.0)
    else:
        blend = (remaining <= 0.0).astype(float)
    heading = wrap(path_heading + blend * wrap(float(goal[2]) - path_heading))
    poses = np.stack([x, y, heading], axis=-1)
    return Reference(poses=poses, remaining=float(d0), lateral_error=lateral, segment=seg)
