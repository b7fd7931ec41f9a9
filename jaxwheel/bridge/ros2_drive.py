"""The chair driven over ROS 2 (``ros2.cmd_vel_out=true``, issue 22): a ROS WHILL driver owns
the serial port, so the bridge publishes ``geometry_msgs/Twist`` on ``/cmd_vel`` and takes its
odometry from the driver's ``/odom`` instead of the serial link.

:class:`Ros2DriveLink` stands in for :class:`~jaxwheel.bridge.whill_link.WhillLink` (the same
attributes and methods the bridge uses): a command from the control thread is one store and an
event, published by the ROS 2 thread at once; zero and release are published on the caller's
thread at shutdown. The driver's odometry pose (its own odom frame, from where it started) is
composed with ``initial_pose``, the bridge's odom frame. The watchdog's odometry staleness
covers a driver that went quiet; the driver's own ``cmd_vel`` timeout stops the chair when the
bridge dies (there is no guardian without a port).
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np

from jaxwheel.angles import wrap
from jaxwheel.bridge.protocol import ParserStats


class Ros2DriveLink:
    """``send_velocity`` / ``send_stop`` / ``release`` as Twists; odometry from /odom."""

    def __init__(self, initial_pose, on_odometry) -> None:
        self.initial_pose = np.asarray(initial_pose, float)
        self.on_odometry = on_odometry  # (pose (3,) in the bridge's odom frame, (v, w), time)
        self.parser = type("NoParser", (), {"stats": ParserStats()})()  # (no frames)
        self.opens = 0
        self.last_write_s = 0.0
        self.last_command = (0.0, 0.0)
        self.pending: tuple[float, float] | None = None  # for the ROS 2 thread
        self.ros2 = None  # BridgeRos2, set when it starts (publish_pending, publish_twist)
        self.odometry_messages = 0
        self._closed = threading.Event()

    @property
    def connected(self) -> bool:
        return self.opens > 0 and not self._closed.is_set()

    def open(self) -> None:
        self.opens += 1

    def poll(self) -> int:
        """(the serial thread's loop: nothing to read here; odometry comes on the ROS 2 thread)"""
        self._closed.wait(0.1)
        return 0

    def close(self) -> None:
        self._closed.set()

    def send_velocity(self, v: float, w: float) -> tuple[int, int]:
        self.last_command = (float(v), float(w))
        self.pending = self.last_command
        if self.ros2 is not None:
            self.ros2.wake.set()
        return 0, 0

    def send_stop(self) -> None:
        self.send_velocity(0.0, 0.0)

    def release(self) -> None:
        """Zero at once (the ROS 2 thread may be stopping); the driver keeps the chair."""
        self.last_command, self.pending = (0.0, 0.0), None
        if self.ros2 is not None:
            self.ros2.publish_twist(0.0, 0.0)

    def stop_data_stream(self) -> None:
        pass

    def publish_pending(self, ros2) -> None:
        """On the ROS 2 thread: the latest command, if one came since."""
        command, self.pending = self.pending, None
        if command is not None:
            start = time.monotonic()
            ros2.publish_twist(*command)
            self.last_write_s = time.monotonic() - start

    def driver_odometry(self, pose: np.ndarray, velocity: np.ndarray, now: float) -> None:
        """The driver's odometry (its odom frame) -> the bridge's (from ``initial_pose``)."""
        x0, y0, t0 = self.initial_pose
        c, s = math.cos(t0), math.sin(t0)
        composed = np.array([x0 + c * pose[0] - s * pose[1], y0 + s * pose[0] + c * pose[1],
                             wrap(t0 + pose[2])])
        self.odometry_messages += 1
        self.on_odometry(composed, np.asarray(velocity, float), now)
