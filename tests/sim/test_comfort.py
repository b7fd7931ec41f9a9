"""Comfort metrics (jaxwheel.sim.comfort): each on a motion whose value is known by hand."""

import math

import numpy as np
import pytest
from scipy import signal

from jaxwheel.errors import ConfigError
from jaxwheel.sim.comfort import (
    METRIC_KEYS,
    ComfortConfig,
    comfort_aggregate,
    comfort_line,
    comfort_metrics,
    reversals,
    wd_filter,
    wd_weighted_rms,
)

DT = 0.1


def ride(v, w, dt=DT):
    """Poses integrated from (v, w) samples (Euler: enough for heading sums)."""
    v, w = np.asarray(v, float), np.asarray(w, float)
    theta = np.concatenate([[0.0], np.cumsum(w[:-1] * dt)])
    x = np.concatenate([[0.0], np.cumsum(v[:-1] * np.cos(theta[:-1]) * dt)])
    y = np.concatenate([[0.0], np.cumsum(v[:-1] * np.sin(theta[:-1]) * dt)])
    return dt * np.arange(v.size), np.stack([x, y, theta], 1), np.stack([v, w], 1)


def test_short_trajectory_is_null_with_a_reason():
    out = comfort_metrics([0.0, 0.1], np.zeros((2, 3)), np.zeros((2, 2)))
    assert all(out[k] is None for k in METRIC_KEYS)
    assert "2 samples" in out["null_reason"]
    agg = comfort_aggregate([{"outcome": "reached", "comfort": out}])
    assert agg["seat_wd_rms"]["n"] == 0  # left out, not NaN in a mean
    assert "n=0" in comfort_line(agg)


def test_straight_constant_speed_is_still():
    t, pose, vel = ride(np.full(50, 0.3), np.zeros(50))
    out = comfort_metrics(t, pose, vel, plan_poses=np.array([[0, 0, 0], [2, 0, 0.0]]))
    assert out["excess_rotation_rad"] == 0.0 and out["w_reversals"] == 0
    assert out["lin_jerk_rms"] == pytest.approx(0.0, abs=1e-9)
    assert out["seat_wd_rms"] == pytest.approx(0.0, abs=1e-9)


def test_weaving_counts_rotation_reversals_and_saturation():
    n = 200
    w = 0.2 * np.sign(np.sin(2 * np.pi * np.arange(n) * DT / 4.0))  # +-0.2 rad/s, 4 s period
    t, pose, vel = ride(np.full(n, 0.3), w)
    out = comfort_metrics(t, pose, vel, plan_poses=np.array([[0, 0, 0], [6, 0, 0.0]]),
                          w_limits=(-0.2, 0.2))
    assert out["total_heading_change_rad"] == pytest.approx(0.2 * DT * np.count_nonzero(w[:-1]))
    assert out["excess_rotation_rad"] == pytest.approx(out["total_heading_change_rad"])
    assert out["w_reversals"] == 9  # 20 s of a 4 s square wave: 10 half periods
    assert out["w_saturated_fraction"] == pytest.approx(np.mean(np.abs(w) >= 0.19))
    assert out["lat_accel_rms"] == pytest.approx(0.3 * 0.2 * math.sqrt(np.mean(w != 0)))


def test_reversal_band_is_a_hysteresis():
    assert reversals(np.array([0.01, -0.01, 0.01, -0.01]), 0.02) == 0
    assert reversals(np.array([0.03, 0.01, -0.01, -0.03, 0.03]), 0.02) == 2


def test_wd_weighting_matches_iso_2631_table_values():
    """ISO 2631-1 W_d gains: 0.4 Hz 0.713, 1 Hz 1.011, 2 Hz 0.890, 4 Hz 0.512 (the standard's tabulated W_d)."""
    b, a = wd_filter()
    f = np.array([0.4, 1.0, 2.0, 4.0])
    _, h = signal.freqs(b, a, 2 * np.pi * f)
    np.testing.assert_allclose(np.abs(h), [0.713, 1.011, 0.890, 0.512], atol=2e-3)
    t = np.arange(0, 100, 0.01)  # a fine-sampled sine: the weighted RMS is gain / sqrt 2
    assert wd_weighted_rms(np.sin(2 * np.pi * t), 0.01) == pytest.approx(1.011 / math.sqrt(2),
                                                                          rel=0.01)


def test_seat_ahead_of_the_axle_feels_angular_acceleration():
    n = 60
    w = np.where(np.arange(n) % 20 < 10, 0.2, -0.2)  # turning in place, reversing each second
    t, pose, vel = ride(np.zeros(n), w)
    on_axle = comfort_metrics(t, pose, vel, cfg=ComfortConfig(seat_x_m=0.0))
    ahead = comfort_metrics(t, pose, vel, cfg=ComfortConfig(seat_x_m=0.5))
    assert ahead["seat_wd_rms_y"] > 10 * max(on_axle["seat_wd_rms_y"], 1e-6)


def test_bad_config_names_the_field():
    with pytest.raises(ConfigError, match="comfort.saturation_fraction"):
        ComfortConfig(saturation_fraction=1.5)


def test_aggregate_tables_comfort_with_intervals_and_leaves_nulls_out(tmp_path):
    import json

    import yaml

    from jaxwheel.apps import aggregate

    job = tmp_path / "runs" / "0"
    (job / ".hydra").mkdir(parents=True)
    (job / ".hydra" / "overrides.yaml").write_text(yaml.safe_dump(["controller=a"]))
    eps = [{"name": f"e{i}", "seed": 0, "outcome": "reached", "sim_time_s": 10.0,
            "comfort": {"w_reversals": r}} for i, r in enumerate((2, 4, 6))]
    eps.append({"name": "short", "seed": 0, "outcome": "reached", "sim_time_s": 0.1,
                "comfort": {"w_reversals": None, "null_reason": "2 samples"}})
    (job / "results.json").write_text(json.dumps({"episodes": eps}))
    result = aggregate.aggregate_dir(tmp_path / "runs", tmp_path / "out", plots=False)
    assert result["groups"][0]["metrics"]["w_reversals"]["mean"] == pytest.approx(4.0)
    assert result["groups"][0]["metrics"]["w_reversals"]["n"] == 3  # the null is left out
    assert "| 4.0 [" in (tmp_path / "out" / "comfort.md").read_text()
