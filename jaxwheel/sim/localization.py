"""LiDAR localisation for the simulator: wheel odometry with drift, KISS-ICP on the cloud, REP-105.

``sim.localization=lidar`` (``true``: the chair's own estimate, today's true pose + white noise,
for ablations and fast sweeps). Per control period:

- :meth:`Localizer.predict` (after the physics stage): the :class:`WheelOdometry` integrates the
  true motion seen through a seeded drift model (per-episode scale errors of the wheel radius
  and the track width, random walks growing with the distance and the turn), the ``odom``
  frame's ``odom -> base_link``;
- :meth:`Localizer.correct` (after the sense stage, on every scan): KISS-ICP (``kiss-icp`` on
  PyPI: its voxel map, adaptive threshold and point-to-point registration, composed as its own
  ``KissICP.register_frame`` does) registers the cloud with the current estimate (the latest
  correction composed with wheel odometry) as the initial guess; the result, kept planar,
  gives the ``map -> odom`` correction of REP-105. A planar scan is lifted to 3-D points at the
  mount height.

The pose the mapper, the planner and the controller use is ``map -> odom`` composed with
``odom -> base_link``. Bad input: NaN rows are dropped; a registration on too few points, a
non-finite result, a correction jump beyond ``max_jump_m`` / ``max_jump_rad`` or an overlap
with the map below ``min_overlap`` is rejected
(the frame is not added to the map) and the estimate follows wheel odometry, with an event;
after ``max_fallback_s`` of rejected frames :attr:`Localizer.lost` says why (a safe stop).

:func:`trajectory_errors` measures the estimate against the truth with ``evo`` (ATE and RPE per
metre), the summary's ``localization``. Both libraries are imported only in ``lidar`` mode.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Optional

import numpy as np

from jaxwheel.errors import require

MODES = ("true", "lidar")


@dataclass
class WheelOdometryConfig:
    """Wheel odometry's error model (``sim.localizer.odometry``), drawn from the episode's seed.

    Systematic: the distance scale (wheel radius) and the rotation scale (effective track
    width: tyre compression, floor) are off by a per-episode factor ~ N(1, std). Random: each
    period's increment gets N(0, xy_noise^2 * d) on x and y and N(0, yaw_noise_per_m^2 * d +
    yaw_noise_per_rad^2 * |dtheta|) on the heading (d the distance driven): random walks whose
    spread grows with the square root of the motion, independent of the control rate. The
    defaults are assumptions of the order of an uncalibrated differential drive (UMBmark-style
    systematic errors of ~1 % in distance, ~2 % in rotation), not measured on the WHILL.
    """

    scale_v_std: float = 0.01  # fraction, per episode
    scale_w_std: float = 0.02  # fraction, per episode
    xy_noise: float = 0.01  # m per sqrt(m driven)
    yaw_noise_per_m: float = 0.005  # rad per sqrt(m driven)
    yaw_noise_per_rad: float = 0.01  # rad per sqrt(rad turned)

    def __post_init__(self) -> None:
        for name in ("scale_v_std", "scale_w_std", "xy_noise", "yaw_noise_per_m",
                     "yaw_noise_per_rad"):
            value = getattr(self, name)
            require(math.isfinite(value) and value >= 0, name, f"must be >= 0, got {value}")


@dataclass
class LocalizerConfig:
    """KISS-ICP LiDAR odometry and its fallback (``sim.localizer``; used when
    ``sim.localization=lidar``). KISS-ICP's own defaults where not said otherwise."""

    # KISS-ICP's voxel map: voxel edge (KISS-ICP's default is max_range / 100; 0.1-0.5 m
    # measured, see fixed_threshold_m), points per voxel, the map's reach.
    voxel_size_m: float = 0.2
    max_points_per_voxel: int = 20
    max_range_m: float = 20.0
    # The registration's threshold sigma (correspondences within 3 sigma, robust kernel sigma):
    # fixed, since wheel odometry's guess is good to a few cm a frame. KISS-ICP's adaptive one
    # (null: initial_threshold_m, updated past min_motion_m; its model error weighs rotation by
    # max_range) stayed at ~1 m here and followed the odometry's drift (paper_corridor planar,
    # KISS-ICP's downsampling: ATE RMSE 0.019-0.060 m adaptive, 0.007-0.016 fixed at 0.1).
    # Offline on recorded true paths, ATE RMSE (max) with the shuffled downsampling, voxel 0.2 /
    # 0.1 m and this threshold 0.1 / 0.05 m: RS-Helios paper_corridor 0.2/0.1 0.013-0.014,
    # 0.2/0.05 0.007-0.009 (0.021), 0.1/0.05 0.019-0.023; lab_loop 0.2/0.1 0.054 (0.111),
    # 0.2/0.05 0.015 (0.048), 0.1/0.1 0.087; planar paper_corridor 0.2/0.1 0.017-0.030,
    # 0.2/0.05 0.010-0.023, 0.1/0.05 0.018-0.021; lab_loop 0.2/0.05 0.031-0.033 (0.061); a
    # straight 13 m corridor (synthetic path) 0.2/0.1 0.092-0.095, 0.2/0.05 0.026-0.049
    # (0.078), 0.1/0.05 0.016-0.017. 0.2/0.05: the best with the RS-Helios, within the targets
    # with the planar scan.
    fixed_threshold_m: Optional[float] = 0.05  # noqa: UP045 (OmegaConf)
    initial_threshold_m: float = 2.0
    min_motion_m: float = 0.1
    max_iterations: int = 500
    convergence: float = 1e-4
    threads: int = 1  # KISS-ICP's TBB threads (the MPC and the mapper share the CPU)
    # Cloud points inside the chair's footprint padded by this much are its own body (dropped).
    self_filter_margin_m: float = 0.05
    # Registration uses points in this base_link height band (m): the floor and the ceiling
    # carry no x/y/yaw on a flat floor, and their ring pattern travels with the sensor, so
    # point-to-point matches on them pull the estimate back (RS-Helios on paper_corridor with
    # them: ATE 0.18 m after 2 s, ~100 ms a frame). A planar scan at the mount height is inside.
    height_band_m: tuple[float, float] = (0.1, 2.0)
    # Register the band's points projected to the mount height's plane (the chair moves in
    # SE(2); the rings' lines on a wall move up and down as the chair drives).
    flatten: bool = True
    # KISS-ICP's voxel downsampling keeps the first point of each voxel. In a dense cloud that
    # is the same ring and azimuth, so the same place in the chair's frame, frame after frame;
    # with the chair moving a few cm a frame (less than a voxel) that pulls the estimate towards
    # no motion. "shuffle" (seeded) keeps a random point per voxel, "first" KISS-ICP's order.
    # Measured offline on paper_corridor's true path, 2 odometry seeds (RS-Helios) / 4 (planar):
    # RS-Helios first ATE RMSE 0.071-0.112 m flattened, 0.036-0.037 in 3-D (~40 ms a frame);
    # shuffle 0.013-0.014 m flattened (~20 ms), 0.038-0.040 in 3-D; planar first 0.007-0.016,
    # shuffle 0.017-0.030; lab_loop planar (3 seeds) first 0.026-0.034, shuffle 0.031-0.036.
    downsample: str = "shuffle"
    # Divergence: a frame whose registration moved the estimate farther than this from the wheel
    # odometry guess, or that had fewer than min_points points, is rejected.
    max_jump_m: float = 0.25
    max_jump_rad: float = 0.2
    min_points: int = 30
    # A failed registration: fewer than this fraction of the frame's points fall in a voxel of
    # the map at the registered pose (a wrong match or a view the map has never seen; with
    # correspondences limited to 3 threshold, a cloud 0.6 m off stays at the guess otherwise).
    min_overlap: float = 0.3
    # Rejected frames for this long in a row: localisation is lost, the episode stops safely.
    max_fallback_s: float = 2.0
    odometry: WheelOdometryConfig = field(default_factory=WheelOdometryConfig)

    def __post_init__(self) -> None:
        for name in ("voxel_size_m", "max_range_m", "initial_threshold_m", "convergence",
                     "max_jump_m", "max_jump_rad", "max_fallback_s"):
            value = getattr(self, name)
            require(math.isfinite(value) and value > 0, name, f"must be > 0, got {value}")
        require(0 <= self.min_overlap <= 1, "min_overlap",
                f"must be in [0, 1], got {self.min_overlap}")
        for name in ("min_motion_m", "self_filter_margin_m"):
            value = getattr(self, name)
            require(math.isfinite(value) and value >= 0, name, f"must be >= 0, got {value}")
        for name in ("max_points_per_voxel", "max_iterations", "min_points"):
            require(getattr(self, name) >= 1, name, f"must be >= 1, got {getattr(self, name)}")
        require(self.fixed_threshold_m is None or self.fixed_threshold_m > 0, "fixed_threshold_m",
                f"must be > 0 m or null, got {self.fixed_threshold_m}")
        band = self.height_band_m
        require(len(band) == 2 and band[0] < band[1], "height_band_m",
                f"must be [z_min, z_max] with z_min < z_max (m), got {list(band)}")
        require(self.downsample in ("shuffle", "first"), "downsample",
                f"must be 'shuffle' or 'first', got {self.downsample!r}")
        require(self.threads >= 0, "threads", f"must be >= 0 (0 = all cores), got {self.threads}")


def normalize_mode(value: Any) -> str:
    """``sim.localization``: 'lidar' or 'true' (Hydra reads ``=true`` as a boolean: 'True')."""
    mode = str(value).lower()
    require(mode in MODES, "localization", f"must be one of {list(MODES)}, got {value!r}")
    return mode


# ---------------------------------------------------------------------------- SE(2) / SE(3)
def se2_compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a ∘ b of planar poses (x, y, theta)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    th = a[2] + b[2]
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1],
                     math.atan2(math.sin(th), math.cos(th))])


def se2_inverse(a: np.ndarray) -> np.ndarray:
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([-c * a[0] - s * a[1], s * a[0] - c * a[1], -a[2]])


def se2_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a^-1 ∘ b: b seen from a."""
    return se2_compose(se2_inverse(a), b)


def se2_to_matrix(p: np.ndarray) -> np.ndarray:
    c, s = math.cos(p[2]), math.sin(p[2])
    return np.array([[c, -s, 0.0, p[0]], [s, c, 0.0, p[1]], [0.0, 0.0, 1.0, 0.0],
                     [0.0, 0.0, 0.0, 1.0]])


def matrix_to_se2(T: np.ndarray) -> np.ndarray:
    """The planar part of a 4x4 pose (the chair drives on a floor: z, roll, pitch dropped)."""
    return np.array([T[0, 3], T[1, 3], math.atan2(T[1, 0], T[0, 0])])


# ---------------------------------------------------------------------------- wheel odometry
class WheelOdometry:
    """Dead reckoning from the true motion through :class:`WheelOdometryConfig`'s errors.

    The odom frame coincides with the map frame at the start (``pose`` = start pose)."""

    def __init__(self, cfg: WheelOdometryConfig, start: np.ndarray, seed: int):
        self.cfg = cfg
        self.rng = np.random.default_rng([int(seed), 4219])  # its own stream (not the JAX keys)
        self.scale_v = 1.0 + cfg.scale_v_std * self.rng.standard_normal()
        self.scale_w = 1.0 + cfg.scale_w_std * self.rng.standard_normal()
        self.pose = np.asarray(start, float).copy()
        self._true = self.pose.copy()

    def increment(self, true_delta: np.ndarray) -> np.ndarray:
        """The odometry's increment for the true body-frame increment (dx, dy, dtheta)."""
        cfg, n = self.cfg, self.rng.standard_normal(3)
        d = math.hypot(true_delta[0], true_delta[1])
        xy = self.scale_v * true_delta[:2] + cfg.xy_noise * math.sqrt(d) * n[:2]
        yaw_std = math.sqrt(cfg.yaw_noise_per_m**2 * d + cfg.yaw_noise_per_rad**2 * abs(true_delta[2]))
        return np.array([xy[0], xy[1], self.scale_w * true_delta[2] + yaw_std * n[2]])

    def step(self, pose_true: np.ndarray) -> np.ndarray:
        """Integrate the motion to the new true pose; the new odom -> base_link."""
        pose_true = np.asarray(pose_true, float)
        delta = se2_between(self._true, pose_true)
        self._true = pose_true.copy()
        self.pose = se2_compose(self.pose, self.increment(delta))
        return self.pose


# ---------------------------------------------------------------------------- clouds
def planar_scan_points(ranges: np.ndarray, angles: np.ndarray, range_min: float,
                       range_max: float) -> np.ndarray:
    """A 2-D scan as (N, 3) points in the LiDAR frame (z = 0); no-return beams (at range_max or
    beyond, at or below range_min, NaN) dropped."""
    r = np.asarray(ranges, np.float64)
    ok = np.isfinite(r) & (r > range_min) & (r < range_max)
    a, r = np.asarray(angles, np.float64)[ok], r[ok]
    return np.stack([r * np.cos(a), r * np.sin(a), np.zeros_like(r)], axis=1)


def base_points(points_lidar: np.ndarray, lidar_to_base: np.ndarray, body_box: np.ndarray,
                band: tuple[float, float] = (-np.inf, np.inf)) -> np.ndarray:
    """LiDAR-frame points -> base_link, NaN rows, the chair's own body and points outside the
    height ``band`` dropped.

    ``body_box``: (x_min, x_max, y_min, y_max) of the padded footprint in base_link."""
    p = np.asarray(points_lidar).reshape(-1, 3)
    T = np.asarray(lidar_to_base, dtype=np.float64)
    x0, x1, y0, y1 = (float(v) for v in body_box)
    return _base_points(p, np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3]),
                        x0, x1, y0, y1, float(band[0]), float(band[1]))


def _base_points_kernel(p, R, t, x0, x1, y0, y1, lo, hi):
    """:func:`base_points` in one pass (numba): the numpy version's temporaries cost ~7 ms of
    a 57,600-point RS-Helios frame (paper_corridor, cProfile); the same float64 arithmetic in
    the same order, so the same points."""
    out = np.empty((p.shape[0], 3))
    m = 0
    for i in range(p.shape[0]):
        a, b, c = np.float64(p[i, 0]), np.float64(p[i, 1]), np.float64(p[i, 2])
        z = R[2, 0] * a + R[2, 1] * b + R[2, 2] * c + t[2]
        if not (z > lo and z < hi):  # NaN fails every comparison
            continue
        x = R[0, 0] * a + R[0, 1] * b + R[0, 2] * c + t[0]
        y = R[1, 0] * a + R[1, 1] * b + R[1, 2] * c + t[1]
        if (x > x0 and x < x1 and y > y0 and y < y1) or not (np.isfinite(x) and np.isfinite(y)):
            continue
        out[m, 0], out[m, 1], out[m, 2] = x, y, z
        m += 1
    return out[:m].copy()


def _jit_base_points():
    import numba

    from jaxwheel import numba_cache  # noqa: F401  (kernels cached by source tree)

    return numba.njit(cache=True, nogil=True)(_base_points_kernel)


_base_points = _jit_base_points()


def footprint_box(robot, margin: float) -> np.ndarray:
    """(x_min, x_max, y_min, y_max) of the chair's unpadded footprint + ``margin`` in base_link:
    the self-filter of :func:`base_points`."""
    from dataclasses import replace

    from jaxwheel.robot import footprint_corners

    corners = np.asarray(footprint_corners(replace(robot, footprint_padding=0.0)), float)
    return np.array([corners[:, 0].min() - margin, corners[:, 0].max() + margin,
                     corners[:, 1].min() - margin, corners[:, 1].max() + margin])


def lidar_to_base_matrix(mount: tuple[float, float, float], height: float) -> np.ndarray:
    """The LiDAR frame in base_link: mount (x, y, yaw) at ``height``."""
    T = se2_to_matrix(np.asarray(mount, float))
    T[2, 3] = height
    return T


# ---------------------------------------------------------------------------- KISS-ICP
def in_sorted(keys: np.ndarray, table: np.ndarray) -> np.ndarray:
    """``np.isin(keys, table)`` for a sorted ``table`` by binary search (0.011 vs 0.082 ms a
    frame on paper_corridor: ~200 keys against the map's 110-270 voxels)."""
    if not len(table):
        return np.zeros(len(keys), bool)
    at = np.minimum(np.searchsorted(table, keys), len(table) - 1)
    return table[at] == keys


class LidarOdometry:
    """KISS-ICP's pipeline with an external initial guess and a veto before the map update."""

    def __init__(self, cfg: LocalizerConfig):
        from kiss_icp.config import KISSConfig
        from kiss_icp.config.config import (
            AdaptiveThresholdConfig,
            DataConfig,
            MappingConfig,
            RegistrationConfig,
        )
        from kiss_icp.mapping import get_voxel_hash_map
        from kiss_icp.registration import get_registration
        from kiss_icp.threshold import get_threshold_estimator
        from kiss_icp.voxelization import voxel_down_sample

        kiss = KISSConfig(
            data=DataConfig(max_range=cfg.max_range_m, min_range=0.0, deskew=False),
            mapping=MappingConfig(voxel_size=cfg.voxel_size_m,
                                  max_points_per_voxel=cfg.max_points_per_voxel),
            registration=RegistrationConfig(max_num_iterations=cfg.max_iterations,
                                            convergence_criterion=cfg.convergence,
                                            max_num_threads=cfg.threads),
            adaptive_threshold=AdaptiveThresholdConfig(initial_threshold=cfg.initial_threshold_m,
                                                       min_motion_th=cfg.min_motion_m,
                                                       fixed_threshold=cfg.fixed_threshold_m),
        )
        self.cfg = cfg
        self.rng = np.random.default_rng(0)  # the downsampling's shuffle (reproducible)
        self.voxel = float(cfg.voxel_size_m)
        self._down = voxel_down_sample
        self.map = get_voxel_hash_map(kiss)
        self.registration = get_registration(kiss)
        self.threshold = get_threshold_estimator(kiss)
        self.voxels = np.zeros(0, np.int64)  # keys of the voxels the map was given points in
        self._last_keys: tuple | None = None  # (frame, pose, keys) of the last _keys call

    def register(self, points_base: np.ndarray, guess: np.ndarray) -> tuple[np.ndarray, Any]:
        """The planar pose that aligns the cloud (base_link) to the map from ``guess`` (x, y,
        theta); and the frame's downsampled points to :meth:`accept`."""
        if self.cfg.downsample == "shuffle":  # see LocalizerConfig.downsample
            # np.take gathers the same rows as fancy indexing, ~4x faster (0.10 vs 0.42 ms for
            # a 27,700-point RS-Helios band).
            points_base = np.take(points_base, self.rng.permutation(len(points_base)), axis=0)
        frame = self._down(points_base, 0.5 * self.voxel)
        source = self._down(frame, 1.5 * self.voxel)
        sigma = self.threshold.get_threshold()
        T = self.registration.align_points_to_map(
            points=source, voxel_map=self.map, initial_guess=se2_to_matrix(guess),
            max_correspondance_distance=3.0 * sigma, kernel=sigma)
        return (matrix_to_se2(T) if np.all(np.isfinite(T)) else np.full(3, np.nan)), frame

    def accept(self, frame: np.ndarray, guess: np.ndarray, pose: np.ndarray) -> None:
        """Add the frame at ``pose`` and update the threshold's model deviation (guess -> pose)."""
        T = se2_to_matrix(pose)
        self.threshold.update_model_deviation(np.linalg.inv(se2_to_matrix(guess)) @ T)
        self.map.update(frame, T)
        self.voxels = np.union1d(self.voxels, self._keys(frame, pose))

    def overlap(self, frame: np.ndarray, pose: np.ndarray) -> float:
        """The fraction of the frame's points (base_link) in a voxel of the map at ``pose``
        (1 while the map is empty: the first frame starts it)."""
        if not len(self.voxels):
            return 1.0
        return float(np.mean(in_sorted(self._keys(frame, pose), self.voxels)))

    def _keys(self, frame: np.ndarray, pose: np.ndarray) -> np.ndarray:
        """The voxel keys of the frame at ``pose``; the last call's are reused (the veto's
        overlap and :meth:`accept` ask for the same frame at the same pose)."""
        last = self._last_keys
        if last is not None and last[0] is frame and np.array_equal(last[1], pose):
            return last[2]
        keys = self._voxel_keys(frame, pose)
        self._last_keys = (frame, np.array(pose, float), keys)
        return keys

    def _voxel_keys(self, frame: np.ndarray, pose: np.ndarray) -> np.ndarray:
        T = se2_to_matrix(pose)
        cells = np.floor((frame @ T[:3, :3].T + T[:3, 3]) / self.voxel).astype(np.int64)
        cells += 1 << 20  # non-negative within +-200 km at 0.2 m voxels
        return (cells[:, 0] << 42) | (cells[:, 1] << 21) | cells[:, 2]


# ---------------------------------------------------------------------------- the localiser
class Localizer:
    """REP-105 for the simulator: ``map -> odom`` (from KISS-ICP) ∘ ``odom -> base_link``
    (wheel odometry). One per episode (:meth:`reset`)."""

    def __init__(self, cfg: LocalizerConfig, body_box: np.ndarray):
        self.cfg = cfg
        self.body_box = np.asarray(body_box, float)

    def reset(self, start: np.ndarray, seed: int) -> None:
        self.follow(WheelOdometry(self.cfg.odometry, start, seed))

    def follow(self, odometry) -> None:
        """Start over on ``odometry``: anything whose ``pose`` is ``odom -> base_link`` (the
        simulator's :class:`WheelOdometry`; the bridge's chair odometry, set per frame)."""
        self.odometry = odometry
        self.lidar = LidarOdometry(self.cfg)
        self.map_to_odom = np.zeros(3)
        self.odom_log: list[np.ndarray] = [np.array(odometry.pose, float)]
        self.frames = self.rejected = 0
        self.fallback_since: float | None = None
        self.lost = ""  # why localisation is lost ("" while it is not)

    @property
    def estimate(self) -> np.ndarray:
        """map -> base_link."""
        return se2_compose(self.map_to_odom, self.odometry.pose)

    def predict(self, pose_true: np.ndarray) -> np.ndarray:
        """Wheel odometry to the chair's new true pose; the estimate (map -> base_link)."""
        self.odom_log.append(self.odometry.step(pose_true).copy())
        return self.estimate

    def correct(self, t: float, points_lidar: np.ndarray, lidar_to_base: np.ndarray
                ) -> tuple[np.ndarray, str]:
        """Register a cloud (LiDAR frame, NaN rows allowed); the estimate and an event text
        ("" when nothing worth telling happened)."""
        self.frames += 1
        pts = base_points(points_lidar, lidar_to_base, self.body_box, self.cfg.height_band_m)
        if self.cfg.flatten:
            pts[:, 2] = lidar_to_base[2, 3]
        guess = self.estimate
        why = ""
        if len(pts) < self.cfg.min_points:
            why = f"{len(pts)} points (< min_points {self.cfg.min_points})"
        else:
            pose, frame = self.lidar.register(pts, guess)
            why = self._veto(guess, pose, frame)
        if why:
            return self.estimate, self._reject(t, why)
        self.lidar.accept(frame, guess, pose)
        self.map_to_odom = se2_compose(pose, se2_inverse(self.odometry.pose))
        event = ""
        if self.fallback_since is not None:
            event = f"localization: KISS-ICP registering again after {t - self.fallback_since:.1f} s"
        self.fallback_since = None
        return self.estimate, event

    def _veto(self, guess: np.ndarray, pose: np.ndarray, frame: np.ndarray) -> str:
        if not np.all(np.isfinite(pose)):
            return "registration failed (non-finite pose)"
        step = se2_between(guess, pose)
        jump, turn = math.hypot(step[0], step[1]), abs(step[2])
        if jump > self.cfg.max_jump_m or turn > self.cfg.max_jump_rad:
            return (f"jump of {jump:.2f} m / {turn:.2f} rad from the wheel odometry guess "
                    f"(bound {self.cfg.max_jump_m:g} m / {self.cfg.max_jump_rad:g} rad)")
        overlap = self.lidar.overlap(frame, pose)
        if overlap < self.cfg.min_overlap:
            return (f"registration failed: {100 * overlap:.0f} % of the points on the map "
                    f"(min_overlap {self.cfg.min_overlap:g})")
        return ""

    def _reject(self, t: float, why: str) -> str:
        """A rejected frame: the estimate follows wheel odometry; lost after max_fallback_s."""
        self.rejected += 1
        first = self.fallback_since is None
        if first:
            self.fallback_since = t
        if t - self.fallback_since >= self.cfg.max_fallback_s - 1e-9 and not self.lost:
            self.lost = (f"localization lost: KISS-ICP rejected every frame for "
                         f"{t - self.fallback_since:.1f} s (last: {why})")
            return self.lost
        return f"localization: KISS-ICP frame rejected ({why}); wheel odometry" if first else ""

    def summary(self, t: np.ndarray, pose_true: np.ndarray, pose_est: np.ndarray) -> dict:
        """The summary's ``localization``: evo's ATE/RPE of the estimate and of wheel odometry
        alone (its drift per metre), frames registered and rejected."""
        out = {"mode": "lidar", **trajectory_errors(t, pose_true, pose_est)}
        odom = np.stack(self.odom_log[: len(t)])
        if len(odom) == len(t):
            errs = trajectory_errors(t, pose_true, odom)
            out["odom_ate_rmse_m"] = errs["ate_rmse_m"]
            out["odom_rpe_rmse_m_per_m"] = errs["rpe_rmse_m_per_m"]
        out.update(frames=self.frames, frames_rejected=self.rejected)
        return out


# ---------------------------------------------------------------------------- evo
def _evo_trajectory(t: np.ndarray, poses: np.ndarray):
    from evo.core.trajectory import PoseTrajectory3D

    poses = np.asarray(poses, float)
    xyz = np.column_stack([poses[:, 0], poses[:, 1], np.zeros(len(poses))])
    half = 0.5 * poses[:, 2]
    quat = np.column_stack([np.cos(half), np.zeros((len(poses), 2)), np.sin(half)])  # w x y z
    return PoseTrajectory3D(positions_xyz=xyz, orientations_quat_wxyz=quat,
                            timestamps=np.asarray(t, float))


def trajectory_errors(t: np.ndarray, pose_true: np.ndarray, pose_est: np.ndarray,
                      rpe_delta_m: float = 1.0) -> dict[str, float | None]:
    """evo's ATE (translation, no alignment: the estimate is used in the map frame as it is) and
    RPE over ``rpe_delta_m`` of true path (all pairs, translation) per metre. RPE is None on a
    path shorter than ``rpe_delta_m``."""
    from evo.core import metrics
    from evo.core.filters import FilterException

    ref, est = _evo_trajectory(t, pose_true), _evo_trajectory(t, pose_est)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    out: dict[str, float | None] = {
        "ate_rmse_m": float(ape.get_statistic(metrics.StatisticsType.rmse)),
        "ate_max_m": float(ape.get_statistic(metrics.StatisticsType.max)),
        "rpe_rmse_m_per_m": None,
    }
    rpe = metrics.RPE(metrics.PoseRelation.translation_part, delta=rpe_delta_m,
                      delta_unit=metrics.Unit.meters, all_pairs=True, pairs_from_reference=True)
    try:
        rpe.process_data((ref, est))
    except (FilterException, metrics.MetricsException):
        return out
    out["rpe_rmse_m_per_m"] = float(rpe.get_statistic(metrics.StatisticsType.rmse)) / rpe_delta_m
    return out
