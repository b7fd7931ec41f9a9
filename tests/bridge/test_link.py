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


def test_odometry_drops_implausible_samples_a_checksum_let_through():
    # The same arc as above at 50 Hz, with garbage angles spliced in every 37th sample (what a
    # corrupt frame that passed the 8-bit checksum decodes to): the rejected samples only cost
    # their own and the next sample's motion; unguarded, the pose is ruined.
    v, w, dt, n = 0.4, 0.3, 0.02, 400
    t = dt * np.arange(n)
    wrap = lambda a: (a + math.pi) % (2 * math.pi) - math.pi  # noqa: E731
    phi_r = wrap(-(v + w * B / 2) * t / R)
    phi_l = wrap((v - w * B / 2) * t / R)
    v_r_kmh = -(v + w * B / 2) * 3.6
    v_l_kmh = (v - w * B / 2) * 3.6
    rng = np.random.default_rng(0)
    guarded = WheelOdometry(R, B, max_wheel_speed=2.5, min_interval=dt)
    plain = WheelOdometry(R, B)
    clean = WheelOdometry(R, B, max_wheel_speed=2.5, min_interval=dt)
    bad = set(range(20, n, 37))
    for i in range(n):
        clean.update(phi_r[i], phi_l[i], v_r_kmh, v_l_kmh, now=t[i])
        a_r, a_l = (rng.uniform(-math.pi, math.pi, 2) if i in bad else (phi_r[i], phi_l[i]))
        guarded.update(a_r, a_l, v_r_kmh, v_l_kmh, now=t[i])
        plain.update(a_r, a_l, v_r_kmh, v_l_kmh)
    assert clean.rejected == 0  # real motion at 0.4 m/s is never dropped
    assert guarded.rejected >= len(bad)  # each garbage sample and (mostly) the one after it
    lost = 2 * len(bad) * (v + w * B / 2) * dt  # at most two samples of travel per bad frame
    assert np.abs(guarded.pose[:2] - clean.pose[:2]).max() <= lost
    assert abs(wrap(guarded.pose[2] - clean.pose[2])) <= 2 * len(bad) * w * dt + 1e-9
    assert np.abs(plain.pose[:2] - clean.pose[:2]).max() > 5 * lost  # the guard matters
    # A long gap (odometry frozen, the chair kept going) is motion, not corruption.
    gap = WheelOdometry(R, B, max_wheel_speed=2.5, min_interval=dt)
    gap.update(phi_r[0], phi_l[0], now=0.0)
    gap.update(phi_r[30], phi_l[30], v_r_kmh, v_l_kmh, now=t[30])
    assert gap.rejected == 0 and gap.pose[0] > 0.2
