"""LiDAR localisation (jaxwheel.sim.localization): wheel odometry's drift, KISS-ICP on short
synthetic sequences, the fallback and the safe stop, evo's trajectory errors, the closed loop."""

import math

import numpy as np
import pytest

from jaxwheel.control.interface import STATUS_OK, ControlOutput
from jaxwheel.errors import ConfigError
from jaxwheel.maps.grid import OccupancyGrid
from jaxwheel.planning import PlannerConfig
from jaxwheel.robot import WheelchairParams
from jaxwheel.sim.config import SimConfig
from jaxwheel.sim.episode import Navigator
from jaxwheel.sim.localization import (
    Localizer,
    LocalizerConfig,
    WheelOdometry,
    WheelOdometryConfig,
    base_points,
    in_sorted,
    lidar_to_base_matrix,
    se2_compose,
    trajectory_errors,
)

BODY = np.array([-0.30, 0.785, -0.33, 0.33])
MOUNT = lidar_to_base_matrix((0.6, 0.2, 0.0), 0.8)
DRIFTY = WheelOdometryConfig(scale_v_std=0.03, scale_w_std=0.08, xy_noise=0.02)


def room_points(seed=0):
    """Walls of a 6 m x 4 m room and two pillars as 3-D points (2 cm apart, z 0.1-1.5 m)."""
    s = np.arange(0.0, 1.0, 0.02 / 6.0)
    outline = [np.column_stack([6 * s, 0 * s]), np.column_stack([6 * s, 0 * s + 4]),
               np.column_stack([0 * s, 4 * s]), np.column_stack([0 * s + 6, 4 * s])]
    a = np.linspace(0, 2 * np.pi, 60, endpoint=False)
    outline += [np.column_stack([2 + 0.15 * np.cos(a), 1 + 0.15 * np.sin(a)]),
                np.column_stack([4 + 0.2 * np.cos(a), 3 + 0.2 * np.sin(a)])]
    xy = np.concatenate(outline)
    z = np.random.default_rng(seed).uniform(0.1, 1.5, len(xy))
    return np.column_stack([xy, z])


WORLD = room_points()


def cloud_at(pose, noise=0.005, seed=0):
    """The world seen from the LiDAR at base pose ``pose`` (LiDAR frame, every point visible)."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    base = WORLD.copy()
    base[:, :2] -= pose[:2]
    base[:, :2] = base[:, :2] @ np.array([[c, -s], [s, c]])
    lidar = (base - MOUNT[:3, 3]) @ MOUNT[:3, :3]
    return lidar + np.random.default_rng(seed).normal(0, noise, lidar.shape)


def drive():
    """A 4 s arc through the room at 10 Hz: 0.4 m/s, 0.3 rad/s."""
    poses = [np.array([1.0, 2.0, 0.0])]
    for _ in range(40):
        poses.append(se2_compose(poses[-1], np.array([0.04, 0.0, 0.03])))
    return np.array(poses)


def localize(poses, clouds, cfg=None, seed=1):
    loc = Localizer(cfg or LocalizerConfig(odometry=DRIFTY), BODY)
    loc.reset(poses[0], seed)
    est, events = [], []
    for k, (pose, cloud) in enumerate(zip(poses, clouds, strict=True)):
        if k:
            loc.predict(pose)
        estimate, event = loc.correct(0.1 * k, cloud, MOUNT)
        est.append(estimate)
        events += [event] if event else []
    return loc, np.array(est), events


def test_wheel_odometry_is_exact_without_noise_and_drifts_reproducibly_with_it():
    poses = drive()
    exact = WheelOdometry(WheelOdometryConfig(0, 0, 0, 0, 0), poses[0], seed=0)
    assert np.allclose([exact.step(p) for p in poses[1:]], poses[1:], atol=1e-9)
    runs = []
    for _ in range(2):
        odo = WheelOdometry(DRIFTY, poses[0], seed=3)
        runs.append(np.array([odo.step(p) for p in poses[1:]]))
    assert np.array_equal(runs[0], runs[1])
    err = np.hypot(*(runs[0][:, :2] - poses[1:, :2]).T)
    assert err[-1] > 0.01 and err[-1] > err[5]


def test_kiss_icp_corrects_wheel_odometry_drift_and_drops_nan_rows():
    poses = drive()
    clouds = [cloud_at(p, seed=k) for k, p in enumerate(poses)]
    loc, est, events = localize(poses, clouds)
    odom = np.stack(loc.odom_log)
    icp_err = np.hypot(*(est[:, :2] - poses[:, :2]).T)
    odom_err = np.hypot(*(odom[:, :2] - poses[:, :2]).T)
    assert events == [] and loc.rejected == 0
    assert icp_err.max() < 0.03 < odom_err.max()
    # REP-105: the estimate is map -> odom composed with odom -> base_link.
    assert np.allclose(se2_compose(loc.map_to_odom, loc.odometry.pose), est[-1])
    # NaN rows (missing returns) change nothing.
    with_nan = [np.vstack([c, np.full((50, 3), np.nan)]) for c in clouds]
    _, est_nan, _ = localize(poses, with_nan)
    assert np.allclose(est_nan, est, atol=1e-9)


def test_a_jump_falls_back_to_wheel_odometry_and_persistent_rejection_is_lost():
    poses = drive()[:25]
    clouds = [cloud_at(p, seed=k) for k, p in enumerate(poses)]
    # Frame 10 sees the room from 0.5 m and 0.3 rad off (e.g. a wrong match): with
    # correspondences within 3 x 0.05 m the registration stays near the guess, where too few
    # points fall on the map: rejected, odometry carries on.
    clouds[10] = cloud_at(se2_compose(poses[10], np.array([0.5, 0.5, 0.3])), seed=10)
    cfg = LocalizerConfig(odometry=DRIFTY, max_fallback_s=0.5)
    loc, est, events = localize(poses, clouds, cfg)
    assert loc.rejected == 1 and not loc.lost
    assert events[0].startswith("localization: KISS-ICP frame rejected (registration failed: ")
    assert "registering again" in events[1]
    assert np.hypot(*(est[10, :2] - poses[10, :2])) < 0.05
    # No points from frame 12 on (a blinded sensor): lost after max_fallback_s.
    blind = clouds[:12] + [np.full((100, 3), np.nan)] * 13
    loc, _, events = localize(poses, blind, cfg)
    assert loc.lost.startswith("localization lost: KISS-ICP rejected every frame for 0.5 s")
    assert "0 points (< min_points 30)" in events[-2] and events[-1] == loc.lost
    assert loc.rejected == 1 + 13  # the jump, then frames 12-24 (lost at 1.7 s, 0.5 s after 1.2)


def test_registration_points_drop_nan_the_chair_floor_and_ceiling():
    lidar = np.array([[2.0, 0.0, 0.0],  # a wall 2.6 m ahead of base_link, at the mount height
                      [np.nan, np.nan, np.nan],  # no return
                      [-0.5, -0.2, -0.3],  # the chair's own seat
                      [1.5, 0.0, -0.8],  # the floor
                      [1.5, 0.0, 1.8]])  # the ceiling (2.6 m)
    kept = base_points(lidar, MOUNT, BODY, (0.1, 2.0))
    assert np.allclose(kept, [[2.6, 0.2, 0.8]])


def test_sorted_membership_equals_isin():
    # The veto's overlap (LidarOdometry.overlap) uses it in place of np.isin on the map's
    # sorted voxel keys: the same arrays, empty sets too.
    rng = np.random.default_rng(7)
    for _ in range(300):
        table = np.unique(rng.integers(-40, 40, rng.integers(0, 50)))
        keys = rng.integers(-50, 50, rng.integers(0, 30))
        assert np.array_equal(in_sorted(keys, table), np.isin(keys, table))


def test_trajectory_errors_by_evo():
    t = np.arange(50) * 0.1
    truth = np.column_stack([0.05 * np.arange(50), np.zeros(50), np.zeros(50)])
    shifted = truth + [0.0, 0.03, 0.0]  # a constant 3 cm offset: ATE 3 cm, no relative error
    e = trajectory_errors(t, truth, shifted)
    assert e["ate_rmse_m"] == pytest.approx(0.03) and e["ate_max_m"] == pytest.approx(0.03)
    assert e["rpe_rmse_m_per_m"] == pytest.approx(0.0, abs=1e-9)
    stretched = truth * [1.02, 1.0, 1.0]  # 2 % too long: 2 cm per metre
    assert trajectory_errors(t, truth, stretched)["rpe_rmse_m_per_m"] == pytest.approx(0.02, rel=0.06)
    assert trajectory_errors(t[:5], truth[:5], truth[:5])["rpe_rmse_m_per_m"] is None


def test_the_mode_is_checked_and_hydra_booleans_read_as_true():
    assert SimConfig(localization="True").localization == "true"
    assert SimConfig(localization="lidar").localization == "lidar"
    with pytest.raises(ConfigError, match=r"localization: must be one of \['true', 'lidar'\]"):
        SimConfig(localization="slam")
    with pytest.raises(ConfigError, match="max_jump_m: must be > 0"):
        LocalizerConfig(max_jump_m=0.0)


ROBOT = WheelchairParams()


class Scripted:
    """A controller that sends a fixed command (no MPC to compile)."""

    name = "scripted"

    def __init__(self, command):
        self.command = np.asarray(command, float)

    def reset(self):
        pass

    def set_plan(self, path):
        pass

    def compute(self, inp):
        return ControlOutput(command=self.command.copy(), status=STATUS_OK)


def walled_room(width_m, height_m, res=0.05):
    d = np.zeros((int(round(height_m / res)), int(round(width_m / res))), np.int8)
    d[0, :] = d[-1, :] = d[:, 0] = d[:, -1] = 100
    d[20:26, 60:66] = 100  # a pillar at (3.1, 1.1)
    return OccupancyGrid(d, res)


GRID = walled_room(7.0, 4.0)


def scripted_run(sim: SimConfig, command=(0.3, 0.1)):
    nav = Navigator(ROBOT, sim, PlannerConfig(), controller=Scripted(list(command)))
    return nav.run(GRID, [1.5, 2.0, 0.0], [[6.0, 2.0, 0.0]], seed=2)


def test_closed_loop_lidar_localization_in_summary_and_stage_times():
    sim = SimConfig(map_known=True, time_limit_s=6.0, localization="lidar",
                    localizer=LocalizerConfig(odometry=DRIFTY))
    rec = scripted_run(sim)
    loc = rec.summary.localization
    assert loc["mode"] == "lidar" and loc["frames"] == rec.steps - 1 and loc["frames_rejected"] == 0
    assert loc["ate_max_m"] < 0.05 and loc["ate_rmse_m"] < loc["odom_ate_rmse_m"]
    assert loc["rpe_rmse_m_per_m"] is not None
    assert rec.summary.stage_ms["localization"] > 0
    # The pose the controller saw is the estimate, not the truth.
    assert not np.allclose(rec.pose_est[1:], rec.pose_true[1:])
    true_mode = scripted_run(SimConfig(map_known=True, time_limit_s=1.0,
                                       localization="true")).summary
    assert true_mode.localization == {"mode": "true"} and "localization" not in true_mode.stage_ms


def test_closed_loop_lost_localization_is_a_safe_stop():
    sim = SimConfig(map_known=True, time_limit_s=6.0, localization="lidar",
                    localizer=LocalizerConfig(min_points=100_000, max_fallback_s=0.5))
    s = scripted_run(sim).summary
    assert s.outcome == "safe_stop" and s.message.startswith("localization lost")
    assert s.sim_time_s == pytest.approx(0.5)
    assert s.localization["frames_rejected"] == 6
