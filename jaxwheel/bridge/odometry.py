"""Wheel odometry of a WHILL Model CR from its motor angles (reference.md section 4).

The chair reports each motor's angle wrapped to +-pi (s16 x 0.001 rad); the right motor's angle
*decreases* when the chair drives forward. Between two samples::

    ds_R = -r wrap(dphi_R),  ds_L = +r wrap(dphi_L)
    ds = (ds_R + ds_L) / 2,  dth = (ds_R - ds_L) / b
    x += ds cos(th + dth/2),  y += ds sin(th + dth/2),  th += dth

which is exact for a constant-curvature step to second order. Samples must come often enough
that a wheel turns less than pi between them (at 6 km/h: every < 250 ms).

Across a serial outage the chair's motor angles keep counting (they are the chair's, not the
link's), so the first data set 1 after it tells the travel meanwhile, provided no wheel turned
half a revolution or more (the angles are wrapped to +-pi). :func:`outage_travel_bound` bounds
that travel from what the chair does without commands (the last command for its timeout, then
braking); below half a turn the bridge keeps the reference angles and integrates the outage
(:meth:`WheelOdometry.reset_reference` is then not called), else it drops them and flags the
pose uncertain.
"""

from __future__ import annotations

import math

import numpy as np

from jaxwheel.angles import wrap  # the pose's (-pi, pi]; wheel angles wrap as on the wire
from jaxwheel.bridge.protocol import KMH_PER_MPS, wrap_angle


class WheelOdometry:
    """Incremental odometry; the first sample (and the first after :meth:`reset_reference`) only
    sets the reference angles, so a reconnect (the chair's angles may have moved) never jumps.

    With ``max_wheel_speed`` (m/s) and sample times, a sample whose wheel travel since the last
    one exceeds ``max_wheel_speed * max(elapsed, min_interval)`` is not integrated (it only
    becomes the new reference; ``rejected`` counts them): the 8-bit XOR checksum passes one
    corrupt frame in 256, and a frame of garbage angles would turn the pose by up to ~2 rad and
    leave the map built from it useless. A wrong reference costs the next sample too (rejected
    the same way), then integration goes on from good angles.
    """

    def __init__(self, wheel_radius: float, tread: float, pose=(0.0, 0.0, 0.0),
                 max_wheel_speed: float = math.inf, min_interval: float = 0.0) -> None:
        self.r = float(wheel_radius)
        self.b = float(tread)
        self.pose = np.array(pose, dtype=float)
        self.velocity = np.zeros(2)
        self._prev: tuple[float, float] | None = None
        self._prev_time: float | None = None
        self.max_wheel_speed = float(max_wheel_speed)
        self.min_interval = float(min_interval)
        self.samples = 0
        self.rejected = 0
        self._fix: np.ndarray | None = None  # a pose fix for the next sample (set_pose)

    def reset_reference(self) -> None:
        self._prev = None

    def set_pose(self, pose) -> None:
        """Continue from ``pose`` (an external fix) at the next sample; callable from another
        thread than :meth:`update`'s (a single attribute store)."""
        self._fix = np.array(pose, dtype=float).reshape(3)

    def update(self, right_angle: float, left_angle: float, right_speed_kmh: float = 0.0,
               left_speed_kmh: float = 0.0, now: float | None = None) -> np.ndarray:
        v_right = -right_speed_kmh / KMH_PER_MPS
        v_left = left_speed_kmh / KMH_PER_MPS
        velocity = np.array([0.5 * (v_right + v_left), (v_right - v_left) / self.b])
        self.samples += 1
        fix, self._fix = self._fix, None
        if fix is not None:
            self.pose = fix
        if self._prev is None:
            self.velocity = velocity
            self._prev, self._prev_time = (right_angle, left_angle), now
            return self.pose.copy()
        ds_r = -self.r * wrap_angle(right_angle - self._prev[0])
        ds_l = self.r * wrap_angle(left_angle - self._prev[1])
        elapsed = (self.min_interval if now is None or self._prev_time is None
                   else max(now - self._prev_time, self.min_interval))
        self._prev, self._prev_time = (right_angle, left_angle), now
        limit = self.max_wheel_speed * elapsed
        if (max(abs(ds_r), abs(ds_l)) > limit
                or max(abs(v_right), abs(v_left)) > self.max_wheel_speed):
            self.rejected += 1  # implausible: a corrupt frame that passed the checksum
            return self.pose.copy()
        self.velocity = velocity
        ds, dth = 0.5 * (ds_r + ds_l), (ds_r - ds_l) / self.b
        x, y, th = self.pose
        mid = th + 0.5 * dth
        self.pose = np.array([x + ds * math.cos(mid), y + ds * math.sin(mid), wrap(th + dth)])
        return self.pose.copy()


def wheel_speeds(v: float, w: float, tread: float) -> tuple[float, float]:
    """(right, left) wheel speeds (m/s) of a body velocity (v, w)."""
    return v + 0.5 * w * tread, v - 0.5 * w * tread


def outage_travel_bound(speeds, timeout_s: float, decel: float) -> float:
    """The most a wheel can travel (m) with the link down: it keeps the fastest of ``speeds``
    (m/s: the wheel speeds last measured and last commanded) for ``timeout_s`` (the chair's
    command timeout, which started with the last command), then brakes at ``decel`` (m/s^2)."""
    v = max(abs(float(s)) for s in speeds)
    return v * timeout_s + v * v / (2.0 * decel)


def unambiguous_travel(wheel_radius: float) -> float:
    """Wheel travel (m) below which a wrapped motor-angle difference is the true one."""
    return math.pi * wheel_radius


def integrate_motor_angles(angles: np.ndarray, wheel_radius: float, tread: float,
                           pose=(0.0, 0.0, 0.0)) -> np.ndarray:
    """(T, 2) [right, left] motor angles -> (T, 3) poses (the first is ``pose``)."""
    odo = WheelOdometry(wheel_radius, tread, pose)
    return np.stack([odo.update(float(a[0]), float(a[1])) for a in np.asarray(angles)])
