"""What the input threads hand to the control loop: odometry (serial thread), scans (scan
subscriber), the goal (goal socket, start-up) and the plan (planner feeder).

The synchronisation is all here. Each value is an immutable snapshot that its writer replaces
whole: one attribute store, atomic under the GIL, so a reader gets a consistent value with one
attribute read and the control loop never takes a lock or waits. The only lock serialises goal
changes (the new sequence number is read-modify-write; goals are rare, and the control loop only
reads). The planner feeder sleeps on :attr:`SharedInputs.wake_planner` between plans.

Goals from outside (the goal socket, the config) are parsed strictly by :func:`parse_goal`.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from typing import NamedTuple

import numpy as np

from jaxwheel.angles import wrap


class Odometry(NamedTuple):
    pose: np.ndarray  # (3,) x, y, theta in the odom frame
    velocity: np.ndarray  # (2,) v, omega
    time: float  # monotonic time of the data set 1 it came from (-inf: none yet)


class Correction(NamedTuple):
    """REP-105 ``map -> odom`` from the planner process's localiser (zero: odom is the map)."""

    map_to_odom: np.ndarray  # (3,) x, y, theta
    lost: str  # why localisation is lost now ("" = it is not)
    time: float  # monotonic time it arrived (-inf: none yet)

    def map_pose(self, odom_pose: np.ndarray) -> np.ndarray:
        """The estimated pose in the map frame: ``map -> odom`` ∘ ``odom -> base_link``."""
        cx, cy, ct = self.map_to_odom
        c, s = math.cos(ct), math.sin(ct)
        x, y, th = odom_pose
        return np.array([cx + c * x - s * y, cy + s * x + c * y, wrap(ct + th)])


class Goal(NamedTuple):
    pose: np.ndarray | None  # (3,), or None: no goal
    seq: int  # counts goal changes; plans carry the seq of the goal they were made for


class Plan(NamedTuple):
    seq: int  # of the goal it leads to
    path: np.ndarray | None  # (M, 3) poses, or None: no path (planner failed or died)
    sdf: object  # jaxwheel.maps.sdf.SignedDistanceField of the current map, or None
    goal: np.ndarray | None = None  # (3,) where the path ends if the planner moved the goal


# A goal's quaternion is accepted when its norm is within this of 1 and it turns about z only
# (|qx|, |qy| below it): a chair's goal is planar.
QUATERNION_TOLERANCE = 1e-3


class GoalError(ValueError):
    """A goal that is not a pose in the map; the message says why (one short line)."""


class MapBounds(NamedTuple):
    """The bridge's map: origin (x, y, yaw) of its lower-left corner, width and height (m)."""

    origin: tuple[float, float, float]
    width_m: float
    height_m: float

    def contains(self, x: float, y: float) -> bool:
        ox, oy, yaw = self.origin
        c, s = math.cos(yaw), math.sin(yaw)
        u, v = c * (x - ox) + s * (y - oy), -s * (x - ox) + c * (y - oy)
        return 0.0 <= u <= self.width_m and 0.0 <= v <= self.height_m

    def describe(self) -> str:
        ox, oy, yaw = self.origin
        if yaw == 0.0:
            return f"x {ox:g}..{ox + self.width_m:g} m, y {oy:g}..{oy + self.height_m:g} m"
        return f"{self.width_m:g} x {self.height_m:g} m from origin {list(self.origin)}"


def _number(value, name: str) -> float:
    # bool is an int in Python (json's true/false): refused, as are strings and null
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise GoalError(f"{name} must be a number, got {_short(value)}")
    out = float(value)
    if not math.isfinite(out):
        raise GoalError(f"{name} must be finite, got {out}")
    return out


def _short(value, limit: int = 40) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _yaw_of_quaternion(q: list[float]) -> float:
    qx, qy, qz, qw = q
    norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if abs(norm - 1.0) > QUATERNION_TOLERANCE:
        raise GoalError(f"orientation [qx, qy, qz, qw] must be a unit quaternion, norm {norm:.4g}")
    if max(abs(qx), abs(qy)) > QUATERNION_TOLERANCE:
        raise GoalError(f"orientation must turn about z only (qx = {qx:.3g}, qy = {qy:.3g})")
    return 2.0 * math.atan2(qz, qw)


def parse_goal(value, bounds: MapBounds) -> np.ndarray:
    """A goal ``[x, y, yaw]`` or ``[x, y, qx, qy, qz, qw]`` (a unit quaternion about z) ->
    (3,) x, y, yaw. Numbers only (no booleans or strings), finite, (x, y) inside ``bounds``;
    anything else raises :class:`GoalError` saying why."""
    if not isinstance(value, (list, tuple)) or len(value) not in (3, 6):
        raise GoalError(f"expected [x, y, yaw] or [x, y, qx, qy, qz, qw], got {_short(value)}")
    names = ("x", "y", "yaw") if len(value) == 3 else ("x", "y", "qx", "qy", "qz", "qw")
    numbers = [_number(v, n) for v, n in zip(value, names, strict=True)]
    x, y = numbers[:2]
    yaw = numbers[2] if len(numbers) == 3 else _yaw_of_quaternion(numbers[2:])
    if not bounds.contains(x, y):
        raise GoalError(f"({x:.4g}, {y:.4g}) is outside the map ({bounds.describe()})")
    return np.array([x, y, wrap(yaw)])  # (-pi, pi], the package's one wrap


class SharedInputs:
    """The latest odometry, scans, localisation correction, goal and plan."""

    def __init__(self, initial_pose, goal=None, scan_queue: int = 8) -> None:
        self.odometry = Odometry(np.array(initial_pose, dtype=float), np.zeros(2), -math.inf)
        self.scan_time = -math.inf  # of the latest scan
        # (ScanMessage, odometry pose at arrival, None or (cloud points or None, LiDAR in
        # base_link) to localise on, arrival time)
        self.scans: deque = deque(maxlen=scan_queue)
        self.correction = Correction(np.zeros(3), "", -math.inf)
        self.goal = Goal(np.asarray(goal, float) if goal else None, 0)
        self.plan: Plan | None = None
        self.wake_planner = threading.Event()
        self._goal_lock = threading.Lock()

    def publish_odometry(self, pose: np.ndarray, velocity: np.ndarray, now: float) -> bool:
        """The serial thread's new pose; True for the first one."""
        first = self.odometry.time == -math.inf
        self.odometry = Odometry(pose, velocity, now)
        return first

    def add_scan(self, msg, now: float, localize=None) -> bool:
        """A scan, with the odometry pose at its arrival (and what to localise on, if
        anything); True for the first one."""
        first = self.scan_time == -math.inf
        self.scan_time = now
        self.scans.append((msg, self.odometry.pose.copy(), localize, now))
        return first

    def publish_correction(self, map_to_odom: np.ndarray, lost: str, now: float) -> None:
        self.correction = Correction(np.asarray(map_to_odom, float), lost, now)

    def take_scans(self) -> list:
        """The queued (scan, pose) pairs, oldest first (the planner feeder's)."""
        out = []
        while self.scans:
            out.append(self.scans.popleft())
        return out

    def set_goal(self, pose: np.ndarray) -> Goal:
        with self._goal_lock:
            goal = self.goal = Goal(pose, self.goal.seq + 1)
        self.wake_planner.set()
        return goal

    def publish_plan(self, plan: Plan) -> None:
        self.plan = plan

    def path_for(self, goal: Goal) -> Plan | None:
        """The current plan if it has a path to ``goal``, else None (hold still)."""
        plan = self.plan
        if goal.pose is None or plan is None or plan.seq != goal.seq or plan.path is None:
            return None
        return plan
