"""Fast unit tests: scan wire format, watchdog decisions, the chair model, config validation."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from jaxwheel.bridge import protocol as P
from jaxwheel.bridge.chair_sim import ChairModel, empty_world
from jaxwheel.bridge.config import (
    BridgeConfig,
    ChairSimConfig,
    ExportConfig,
    WatchdogConfig,
    default_config_path,
    load_config,
)
from jaxwheel.bridge.scan_link import (
    HEADER,
    ScanFormatError,
    ScanMessage,
    ScanPublisher,
    ScanSubscriber,
    decode_scan,
    encode_scan,
)
from jaxwheel.bridge.watchdog import Watchdog
from jaxwheel.errors import ConfigError
from jaxwheel.robot import WheelchairParams


@given(st.lists(st.floats(0.0, 50.0, width=32), min_size=1, max_size=400), st.integers(0, 2**32 - 1),
       st.floats(0, 1e6))
def test_scan_encoding_round_trips(ranges, seq, stamp):
    msg = ScanMessage(seq, stamp, -math.pi, 0.01, 0.1, 20.0, np.asarray(ranges, np.float32))
    data = encode_scan(msg)
    assert len(data) == 36 + 4 * len(ranges) == HEADER.size + 4 * len(ranges)
    out, used = decode_scan(data + b"\x00\x01")  # trailing bytes belong to the next message
    assert used == len(data) and out.seq == seq and out.stamp == stamp
    np.testing.assert_array_equal(out.ranges, msg.ranges)
    assert decode_scan(data[:-1]) == (None, 0)  # incomplete: wait for more


def test_scan_bad_magic_and_non_loopback_refused():
    with pytest.raises(ScanFormatError, match="magic"):
        decode_scan(b"XXXX" + bytes(40))
    with pytest.raises(ScanFormatError, match="loopback"):
        ScanPublisher("0.0.0.0")


def test_scan_publisher_to_subscriber_over_loopback():
    pub = ScanPublisher("127.0.0.1", 0)
    got = []
    sub = ScanSubscriber("127.0.0.1", pub.port, lambda m, t: got.append(m), reconnect_s=0.05)
    sub.start()
    try:
        deadline = time.monotonic() + 10
        while not pub.clients and time.monotonic() < deadline:
            pub.accept()
            time.sleep(0.01)
        for k in range(5):
            pub.publish(ScanMessage(0, float(k), 0.0, 0.1, 0.1, 5.0,
                                    np.full(30, k, np.float32)))
        while len(got) < 5 and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        sub.stop()
        pub.close()
    assert [m.seq for m in got] == [0, 1, 2, 3, 4]
    assert [float(m.ranges[0]) for m in got] == [0, 1, 2, 3, 4]


def test_a_subscriber_never_started_stops():
    """A start-up that fails after the subscriber is made (e.g. a bad ros2.interface) shuts it
    down before start(): one error line, not a RuntimeError from join()."""
    ScanSubscriber("127.0.0.1", 9, lambda m, t: None).stop()


def _dog(**kw):
    return Watchdog(WatchdogConfig(**kw), period_s=0.05, scans_required=True, t0=0.0)


def test_watchdog_stale_odometry_threshold_and_resume_hysteresis():
    dog = _dog(odom_stale_periods=3, resume_after_s=0.5, scan_stale_s=1.0)
    assert dog.check(1.0, True, "", odom_time=0.86, scan_time=0.9)[0]  # 140 ms < 150 ms
    ok, kind, reason = dog.check(1.0, True, "", odom_time=0.84, scan_time=0.9)
    assert not ok and kind == "odometry" and "160 ms" in reason
    assert len(dog.stops) == 1
    assert not dog.check(1.2, True, "", 1.19, 1.1)[0]  # fresh again, but not for 0.5 s yet
    assert not dog.check(1.6, True, "", 1.59, 1.5)[0]
    ok, kind, _ = dog.check(1.75, True, "", 1.74, 1.7)
    assert ok and kind == "resumed"
    assert len(dog.stops) == 1


def test_watchdog_reports_each_kind_once_per_episode():
    dog = _dog(scan_stale_s=1.0)
    assert dog.check(5.0, False, "read failed", 4.99, 4.9)[1] == "serial"
    assert dog.check(5.05, False, "read failed", 4.99, 4.9)[1] == "serial"
    assert len(dog.stops) == 1
    assert dog.check(5.1, True, "", 5.09, 3.0)[1] == "scans"  # a different fault: recorded
    dog.report("overrun", "controller overrun: 80 ms")
    assert dog.check(5.15, True, "", 5.14, 5.1)[1] == "overrun"
    assert [s.kind for s in dog.stops] == ["serial", "scans", "overrun"]


def _model(**kw):
    cfg = ChairSimConfig(**kw)
    return ChairModel(cfg, empty_world(cfg), WheelchairParams(), now=0.0)


def _run(model, cmd, seconds, t0=0.0, dt=0.005, resend=True):
    t = t0
    model.apply(cmd, t)
    while t < t0 + seconds - 1e-12:
        t += dt
        if resend:
            model.apply(cmd, t)
        model.step(dt, t)
    return t


def test_chair_model_ramps_with_its_accelerations_and_clips_to_limits():
    m = _model()
    front, side = P.velocity_units(1.4, 0.0, 0.496)
    cmd = P.decode_command(P.decode_frame(P.cmd_velocity(front, side)))
    _run(m, cmd, 0.5)
    assert m.v == pytest.approx(m.cfg.limits.accel_v * 0.5, abs=1e-9)  # still ramping
    t = _run(m, cmd, 2.0, t0=0.5)
    assert m.v == pytest.approx(front / 900)
    stop = P.decode_command(P.decode_frame(P.cmd_velocity(0, 0)))
    _run(m, stop, 0.2, t0=t)
    assert m.v == pytest.approx(front / 900 - m.cfg.limits.decel_v * 0.2, abs=1e-9)
    joy = P.decode_command(P.decode_frame(P.cmd_joystick(0, 100)))
    m.apply(joy, 0.0)
    assert m.target == (0.0, -m.cfg.limits.w_max)  # full right = clockwise at the limit


def test_chair_model_motor_angles_follow_reference_signs_and_timeout():
    m = _model(command_timeout_s=0.3)
    cmd = P.decode_command(P.decode_frame(P.cmd_velocity(*P.velocity_units(0.3, 0.0, 0.496))))
    t = _run(m, cmd, 1.0)
    assert m.phi_right < 0 < m.phi_left  # the right motor angle decreases driving forward
    assert m.phi_right == pytest.approx(-m.phi_left)
    _run(m, cmd, 1.0, t0=t, resend=False)  # no more commands
    assert m.v == 0.0 and m.timeouts == 1
    ds = m.data_set_1(1234)
    assert ds.timestamp_ms == 1234 % 201 and abs(ds.right_angle) <= math.pi


def test_chair_model_user_control_flag_releases_host():
    m = _model()
    m.apply(P.decode_command(P.decode_frame(P.cmd_velocity(200, 0))), 0.0)
    assert m.host_control and m.target[0] > 0
    m.apply(P.decode_command(P.decode_frame(P.cmd_joystick(0, 0, P.USER_CONTROL_USER))), 0.1)
    assert not m.host_control and m.target == (0.0, 0.0)


def test_config_files_load_and_bad_values_name_the_field():
    assert load_config(BridgeConfig, default_config_path("bridge")).control_rate_hz == 20.0
    load_config(ChairSimConfig, default_config_path("chair_sim"))
    load_config(ExportConfig, default_config_path("export"))
    with pytest.raises(ConfigError, match="stream_interval_ms"):
        load_config(BridgeConfig, None, ["stream_interval_ms=5"])
    with pytest.raises(ConfigError, match="goal_host: must be a loopback"):
        load_config(BridgeConfig, None, ["goal_host=10.0.0.1"])
    with pytest.raises(ConfigError, match="watchdog.scan_stale_s: must be > 0 with scan_port=5"):
        load_config(BridgeConfig, None, ["scan_port=5", "watchdog.scan_stale_s=0"])
    with pytest.raises(ConfigError, match="limits.decel_v"):
        load_config(ChairSimConfig, None, ["limits.decel_v=-1"])
    with pytest.raises(ConfigError, match="not found"):
        load_config(BridgeConfig, "/nonexistent.yaml")
