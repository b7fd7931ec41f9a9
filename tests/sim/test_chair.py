"""The chair model against closed-form responses and an independent fine Euler integration."""

import jax
import numpy as np
import pytest

from jaxwheel.robot import WheelchairParams
from jaxwheel.sim.chair import chair_params, initial_state, make_chair_step
from jaxwheel.sim.config import ChairConfig, DisturbanceZone

DT = 0.1
SUB = 4
ROBOT = WheelchairParams(a_max=100.0, alpha_max=100.0)


def quiet(**kw):
    base = dict(tau_v=0.0, tau_w=0.0, odom_v_noise=0.0, odom_w_noise=0.0, odom_w_drift=0.0,
                slam_xy_noise=0.0, slam_theta_noise=0.0, substeps=SUB)
    base.update(kw)
    return ChairConfig(**base)


@pytest.fixture(scope="module")
def step():
    return make_chair_step(DT, SUB, "slam")


def run(step, params, commands, pose0=(0.0, 0.0, 0.0), seed=0):
    state = initial_state(np.asarray(pose0))
    key = jax.random.PRNGKey(seed)
    out = []
    for u in commands:
        key, k = jax.random.split(key)
        state, info = step(params, state, np.asarray(u, np.float32), k)
        out.append((np.asarray(state.pose), np.asarray(info.velocity_true),
                    np.asarray(info.velocity_measured), np.asarray(state.odom_pose)))
    return out


def euler_reference(pose0, commands, dt, n=2000):
    """Independent: forward Euler with tiny steps of x' = v cos th, y' = v sin th, th' = w."""
    x, y, th = pose0
    h = dt / n
    for v, w in commands:
        for _ in range(n):
            x += h * v * np.cos(th)
            y += h * v * np.sin(th)
            th += h * w
    return np.array([x, y, np.arctan2(np.sin(th), np.cos(th))])


def test_no_lag_follows_unicycle_arcs(step):
    params = chair_params(ROBOT, quiet())
    rng = np.random.default_rng(1)
    commands = np.stack([rng.uniform(-0.2, 0.4, 20), rng.uniform(-0.2, 0.2, 20)], -1)
    out = run(step, params, commands, pose0=(1.0, -2.0, 0.3))
    ref = euler_reference((1.0, -2.0, 0.3), commands, DT)
    np.testing.assert_allclose(out[-1][0], ref, atol=2e-4)


def test_commands_are_clipped_to_the_input_box(step):
    params = chair_params(ROBOT, quiet())
    out = run(step, params, [(5.0, -3.0)] * 3)
    np.testing.assert_allclose(out[-1][1], [ROBOT.v_max, ROBOT.w_min], atol=1e-6)


def test_first_order_lag_step_response(step):
    tau = 0.3
    params = chair_params(ROBOT, quiet(tau_v=tau, tau_w=tau))
    out = run(step, params, [(0.4, 0.2)] * 10)
    t = DT * np.arange(1, 11)
    v = np.array([o[1][0] for o in out])
    w = np.array([o[1][1] for o in out])
    np.testing.assert_allclose(v, 0.4 * (1 - np.exp(-t / tau)), atol=1e-5)
    np.testing.assert_allclose(w, 0.2 * (1 - np.exp(-t / tau)), atol=1e-5)


def test_acceleration_limit_ramps_speed(step):
    robot = WheelchairParams(a_max=0.5, alpha_max=1.0)
    params = chair_params(robot, quiet())
    out = run(step, params, [(0.4, 0.2)] * 12)
    t = DT * np.arange(1, 13)
    v = np.array([o[1][0] for o in out])
    w = np.array([o[1][1] for o in out])
    np.testing.assert_allclose(v, np.minimum(0.5 * t, 0.4), atol=1e-5)
    np.testing.assert_allclose(w, np.minimum(1.0 * t, 0.2), atol=1e-5)


def test_odometry_drift_accumulates_heading_error(step):
    drift = 0.01
    params = chair_params(ROBOT, quiet(odom_w_drift=drift))
    out = run(step, params, [(0.3, 0.0)] * 50)
    pose, _, _, odom = out[-1]
    assert abs(pose[2]) < 1e-6
    np.testing.assert_allclose(odom[2], drift * 50 * DT, rtol=1e-4)


def test_odometry_noise_is_seeded_and_unbiased(step):
    params = chair_params(ROBOT, quiet(odom_v_noise=0.05))
    a = run(step, params, [(0.3, 0.0)] * 200, seed=3)
    b = run(step, params, [(0.3, 0.0)] * 200, seed=3)
    c = run(step, params, [(0.3, 0.0)] * 200, seed=4)
    meas_a = np.array([o[2][0] for o in a])
    np.testing.assert_array_equal(meas_a, np.array([o[2][0] for o in b]))
    assert not np.array_equal(meas_a, np.array([o[2][0] for o in c]))
    # Mean of 4 sub-step samples each with std 5% of 0.3 m/s: std of the mean 0.0075 m/s.
    assert abs(meas_a.mean() - 0.3) < 4 * 0.0075 / np.sqrt(200)
    assert 0.004 < meas_a.std() < 0.011


def test_disturbance_zone_jolts_only_inside(step):
    zone = DisturbanceZone(x_min=1.0, x_max=1.5, y_min=-1.0, y_max=1.0, v_jolt_std=0.1,
                           w_jolt_std=0.2, period_s=0.2, duration_s=0.1)
    params = chair_params(ROBOT, quiet(), [zone])
    out = run(step, params, [(0.3, 0.0)] * 80, seed=5)
    poses = np.array([o[0] for o in out])
    vel = np.array([o[1] for o in out])
    jolted = np.abs(vel[:, 1]) > 1e-6
    assert jolted.any()
    # A jolt starts in a sub-step inside the zone: within one control step of travel of it.
    x_prev = np.concatenate([[0.0], poses[:-1, 0]])
    assert np.all((x_prev[jolted] >= 1.0 - 0.04) & (x_prev[jolted] <= 1.5 + 0.04))
    assert not np.any(jolted[x_prev < 0.95])
