"""WhillLink (the SDK with its workarounds) + odometry against the chair simulator over a real pty."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from jaxwheel.bridge import protocol as P
from jaxwheel.bridge.odometry import WheelOdometry, integrate_motor_angles
from jaxwheel.bridge.whill_link import LinkError, WhillLink

R, B = 0.1325, 0.496


@pytest.fixture(scope="module")
def sim(link_sim):
    return link_sim


class Reader:
    """Polls the link on a thread like the bridge does; feeds odometry."""

    def __init__(self, link: WhillLink) -> None:
        self.link = link
        self.odo = WheelOdometry(R, B)
        self.samples: list[P.DataSet1] = []
        link.on_data_set_1 = self._on
        self.errors: list[Exception] = []
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _on(self, ds, now):
        self.samples.append(ds)
        self.odo.update(ds.right_angle, ds.left_angle, ds.right_speed_kmh, ds.left_speed_kmh)

    def _run(self):
        while not self._stop.is_set():
            try:
                self.link.poll()
            except LinkError as exc:
                self.errors.append(exc)
                return

    def stop(self):
        self._stop.set()
        self._t.join(2)


def drive(link: WhillLink, v: float, w: float, seconds: float, period: float = 0.05) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        link.send_velocity(v, w)
        time.sleep(period)


@pytest.fixture(scope="module")
def link(sim):
    lk = WhillLink(sim.pty, tread=B, stream_interval_ms=20)
    lk.open()
    reader = Reader(lk)
    yield lk, reader
    reader.stop()
    lk.close()


def test_odometry_matches_simulated_truth(sim, link):
    lk, reader = link
    time.sleep(0.3)
    pose0 = reader.odo.pose.copy()
    truth0 = np.array(sim.status()["pose"])
    for v, w, t in [(0.3, 0.0, 1.0), (0.25, 0.3, 1.5), (0.2, -0.4, 1.0), (-0.15, 0.2, 0.8)]:
        drive(lk, v, w, t)
    lk.send_stop()
    time.sleep(0.8)  # the chair decelerates and the last frames arrive
    truth = sim.status()
    assert not reader.errors
    assert lk.power_on_replies >= 1  # the chair answered power-on with 0x52
    assert truth["host_control"] and truth["odometer"] > 0.8
    # Odometry is relative to where it started; so is the truth delta (start heading 0).
    est = reader.odo.pose - pose0
    true_delta = np.array(truth["pose"]) - truth0
    assert np.hypot(*(est[:2] - true_delta[:2])) < 0.01, (est, true_delta)
    assert abs(P.wrap_angle(est[2] - true_delta[2])) < 0.01
    assert abs(reader.odo.velocity[0]) < 0.01  # stopped: motor speeds read ~0


def test_sdk_fields_survive_between_frames(link):
    lk, reader = link
    time.sleep(0.1)
    # pywhill's refresh() would zero these between frames; we never call it.
    assert lk.whill.power_status == 1
    assert lk.whill.right_motor["angle"] == pytest.approx(reader.samples[-1].right_angle, abs=0.01)


def test_sdk_stop_data_stream_bug_and_workaround(sim, link):
    lk, reader = link
    with pytest.raises(KeyError):
        lk.whill.stop_data_stream()  # the SDK bug the link works around
    lk.stop_data_stream()
    time.sleep(0.2)
    n = len(reader.samples)
    time.sleep(0.3)
    assert len(reader.samples) == n  # the stream stopped
    lk.whill.start_data_stream(20, 1, 4)
    time.sleep(0.3)
    assert len(reader.samples) > n


def test_command_timeout_brakes_and_release_hands_back_control(sim, link):
    lk, _ = link
    before = sim.status()["command_timeouts"]
    drive(lk, 0.3, 0.0, 0.4)
    time.sleep(1.0)  # no commands: > command_timeout_s, then the chair has braked
    st = sim.status()
    assert st["command_timeouts"] == before + 1 and st["v"] == 0.0
    lk.release()
    time.sleep(0.2)
    assert sim.status()["host_control"] is False


def test_joystick_targets_respect_chair_limits(sim, link):
    lk, _ = link
    lk._send(lambda wh: wh.send_joystick(front=100, side=-50))
    time.sleep(0.1)
    st = sim.status()
    assert st["target"][0] == pytest.approx(1.6667)  # full forward = the chair's v_max_forward
    assert st["target"][1] == pytest.approx(0.75)  # negative side turns left: w = +0.5 * w_max
    assert st["v"] <= 1.6667 + 1e-9
    lk.send_stop()
    time.sleep(0.1)


def test_corrupt_frames_ignored_and_counted(sim, link):
    lk, reader = link
    before = lk.parser.stats.corrupt_frames
    n = len(reader.samples)
    st0 = sim.status()
    sim.send("corrupt 0.2")
    sim.read_json("corrupt")
    sim.send("garbage")
    sim.read_json("garbage")
    time.sleep(1.0)
    sim.send("corrupt 0")
    st1 = sim.read_json("corrupt")
    time.sleep(0.2)  # the last frames in flight
    assert not reader.errors
    assert lk.parser.stats.corrupt_frames > before
    # Every good frame arrives except those a corrupted one swallowed: a truncated or
    # wrong-length frame can take the next frame with it (at most two per corruption here).
    sent = st1["frames_sent"] - st0["frames_sent"]
    corrupted = st1["frames_corrupted"] - st0["frames_corrupted"]
    good = len(reader.samples) - n
    assert corrupted > 0 and good >= sent - 3 * corrupted - 3, (sent, corrupted, good)
    assert good > 0


def test_integrate_motor_angles_on_a_circle():
    # Independent reference: a constant-(v, w) arc has a closed form.
    v, w, dt, n = 0.4, 0.3, 0.02, 400
    t = dt * np.arange(n)
    phi_r = -(v + w * B / 2) * t / R
    phi_l = (v - w * B / 2) * t / R
    wrap = lambda a: (a + math.pi) % (2 * math.pi) - math.pi
    poses = integrate_motor_angles(np.stack([wrap(phi_r), wrap(phi_l)], -1), R, B)
    T = t[-1]
    expect = [v / w * math.sin(w * T), v / w * (1 - math.cos(w * T)), wrap(w * T)]
    # The midpoint step replaces each arc by its chord direction with the arc's length: relative
    # error (w dt)^2 / 24 per step, so about v T (w dt)^2 / 24 in position.
    bound = 1.5 * v * T * (w * dt) ** 2 / 24
    np.testing.assert_allclose(poses[-1][:2], expect[:2], atol=bound)
    assert abs(poses[-1][2] - expect[2]) < 1e-9
    assert np.abs(poses[-1][:2] - expect[:2]).max() > bound / 10  # the bound is not vacuous
