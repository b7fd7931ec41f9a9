"""Config schema of the closed-loop simulator (Hydra group ``sim``).

Scenario files (``configs/scenario/*.yaml``, package ``_global_``) set the top-level ``name``,
``start``, ``goal`` / ``goals`` and ``map.path`` and may add ``sim.disturbances`` and
``sim.people``. Everything tunable in the loop is a field here with its default and the reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Optional

from jaxwheel.errors import require
from jaxwheel.maps.config import LidarConfig, MapperConfig
from jaxwheel.ros2.network import peer_problem
from jaxwheel.sim.comfort import ComfortConfig
from jaxwheel.sim.localization import LocalizerConfig, normalize_mode

LOCALIZATION_MODES = ("slam", "odom")


@dataclass
class ChairConfig:
    """The simulated chair's drive: first-order actuator lag, odometry noise and drift.

    Input and acceleration limits come from the robot group (``robot.v_min`` ... ``robot.a_max``).
    """

    # Time constants of the wheel-speed loop. A WHILL answers a joystick step in ~0.2-0.3 s;
    # 0.15 s is a responsive but not instant drive.
    tau_v: float = 0.15  # s
    tau_w: float = 0.15  # s
    # Physics sub-steps per control period (actuator lag and kinematics are integrated at dt/n).
    substeps: int = 4
    # Odometry: multiplicative wheel-speed noise (std, fraction) and a gyro-like heading drift.
    odom_v_noise: float = 0.02
    odom_w_noise: float = 0.02
    odom_w_drift: float = 0.002  # rad/s constant bias of the odometry's yaw rate
    # The controller's pose: "slam" = a localiser close to the truth (the paper runs SLAM on the
    # chair), true pose + Gaussian noise below; "odom" = dead-reckoned odometry (drifts).
    localization: str = "slam"
    slam_xy_noise: float = 0.01  # m (std)
    slam_theta_noise: float = 0.005  # rad (std)

    def __post_init__(self) -> None:
        require(self.tau_v >= 0, "tau_v", f"must be >= 0 s, got {self.tau_v}")
        require(self.tau_w >= 0, "tau_w", f"must be >= 0 s, got {self.tau_w}")
        require(self.substeps >= 1, "substeps", f"must be >= 1, got {self.substeps}")
        for name in ("odom_v_noise", "odom_w_noise", "slam_xy_noise", "slam_theta_noise"):
            value = getattr(self, name)
            require(math.isfinite(value) and value >= 0, name, f"must be >= 0, got {value}")
        require(math.isfinite(self.odom_w_drift), "odom_w_drift", "must be finite")
        require(
            self.localization in LOCALIZATION_MODES,
            "localization",
            f"must be one of {list(LOCALIZATION_MODES)}, got {self.localization!r}",
        )


@dataclass
class DisturbanceZone:
    """An axis-aligned area (e.g. a door threshold) where the chair's velocity gets short jolts.

    While the rotation centre is inside the box, a jolt starts every ``period_s``; a jolt adds
    (dv, dw) ~ N(0, (v_jolt_std, w_jolt_std)) to the actual velocity for ``duration_s`` (the v/w
    spikes of the paper's real run at the lab door). Field names match
    ``jaxwheel.sim.worlds.DisturbanceZone.as_dict()``.
    """

    x_min: float = 0.0
    x_max: float = 0.0
    y_min: float = 0.0
    y_max: float = 0.0
    v_jolt_std: float = 0.08  # m/s
    w_jolt_std: float = 0.15  # rad/s
    period_s: float = 0.3
    duration_s: float = 0.1  # a wheel dropping over a ~2 cm threshold at 0.4 m/s
    name: str = "threshold"

    def __post_init__(self) -> None:
        require(self.x_min <= self.x_max, "x_min", f"must be <= x_max, got {self.x_min} > {self.x_max}")
        require(self.y_min <= self.y_max, "y_min", f"must be <= y_max, got {self.y_min} > {self.y_max}")
        for name in ("v_jolt_std", "w_jolt_std", "duration_s"):
            value = getattr(self, name)
            require(math.isfinite(value) and value >= 0, name, f"must be >= 0, got {value}")
        require(
            math.isfinite(self.period_s) and self.period_s > 0,
            "period_s",
            f"must be > 0 s, got {self.period_s}",
        )


@dataclass
class PedestrianConfig:
    """One person: a disc walking a waypoint route (``jaxwheel.sim.people`` moves it)."""

    # [[x, y], ...] waypoints, >= 2 (typed Any: OmegaConf rejects ints in nested float lists).
    route: list[Any] = field(default_factory=list)
    speed: float = 0.8  # m/s (people walk 0.5-1.2 m/s)
    radius: float = 0.25  # m
    start_delay_s: float = 0.0
    loop: bool = False  # walk the route back and forth instead of stopping at its end

    def __post_init__(self) -> None:
        require(len(self.route) >= 2, "route", f"needs >= 2 waypoints, got {len(self.route)}")
        require(
            all(len(p) == 2 and all(math.isfinite(v) for v in p) for p in self.route),
            "route",
            f"waypoints must be finite [x, y] pairs, got {self.route}",
        )
        self.route = [[float(p[0]), float(p[1])] for p in self.route]
        require(self.speed > 0, "speed", f"must be > 0 m/s, got {self.speed}")
        require(self.radius > 0, "radius", f"must be > 0 m, got {self.radius}")
        require(self.start_delay_s >= 0, "start_delay_s", f"must be >= 0, got {self.start_delay_s}")


@dataclass
class GoalToleranceConfig:
    """When a goal counts as reached (the paper's task: arrive at the pose, facing its heading)."""

    position_m: float = 0.10
    heading_rad: Optional[float] = 0.10  # noqa: UP045 (OmegaConf); None = any heading (BARN)
    speed_mps: Optional[float] = 0.02  # noqa: UP045 (OmegaConf); None = pass through (BARN)
    # The chair must satisfy all three for this long (filters a pass-through at speed ~0).
    hold_s: float = 0.0

    def __post_init__(self) -> None:
        require(self.position_m > 0, "position_m", f"must be > 0 m, got {self.position_m}")
        require(
            self.heading_rad is None or self.heading_rad > 0,
            "heading_rad",
            f"must be > 0 rad or null, got {self.heading_rad}",
        )
        require(
            self.speed_mps is None or self.speed_mps > 0,
            "speed_mps",
            f"must be > 0 m/s or null, got {self.speed_mps}",
        )
        require(self.hold_s >= 0, "hold_s", f"must be >= 0 s, got {self.hold_s}")


@dataclass
class BodyConfig:
    """The chair's 3-D body: its footprint split along x (base_link) into sections, each from
    the floor up to its own height: the collision check against a world's ``objects3d`` and the
    simulated 3-D LiDAR's self-occlusion and self-filter (jaxwheel.sim.objects3d). Defaults: the
    WHILL's back and seat up to 0.945 m, armrests 0.75 m, the footrest low at the front (0.30 m,
    feet included); the split points are assumptions. Sections are clipped to the footprint.
    """

    # [[x_min, x_max, z_max], ...] m (typed Any: OmegaConf rejects ints in nested float lists).
    sections: list[Any] = field(default_factory=lambda: [
        [-0.25, 0.10, 0.945], [0.10, 0.50, 0.75], [0.50, 0.735, 0.30]])

    def __post_init__(self) -> None:
        require(len(self.sections) >= 1, "sections", "needs >= 1 section")
        for i, sec in enumerate(self.sections):
            ok = (len(sec) == 3 and all(math.isfinite(float(v)) for v in sec)
                  and float(sec[0]) < float(sec[1]) and float(sec[2]) > 0)
            require(ok, f"sections[{i}]", f"must be [x_min, x_max, z_max] with x_min < x_max and "
                    f"z_max > 0, got {list(sec)}")
        self.sections = [[float(v) for v in sec] for sec in self.sections]


@dataclass
class SimRos2Config:
    """ROS 2 topics of a simulated episode (issue 22; jaxwheel.sim.ros2_session, cyclonedds):
    the bridge's topics plus /scan, /cmd_vel and /clock (simulated time: stamps are sim time),
    paced to real time x ``rate_factor``; a /goal_pose (frame ``map``) becomes the episode's
    next goal. Off by default."""

    enabled: bool = False
    domain_id: int = 0  # ROS_DOMAIN_ID
    interface: str = ""  # network interface (name or address) for DDS; "" = cyclonedds' pick
    # Unicast discovery peers (addresses or host names, optionally :port) for networks without
    # multicast, as the bridge's ros2.peers.
    peers: list[str] = field(default_factory=list)
    # Simulated seconds per wall-clock second (1 = real time, 2 = twice as fast); 0 = as fast
    # as the loop runs (no pacing).
    rate_factor: float = 1.0
    map_period_s: float = 1.0  # /map at most this often (sim time), when it changed
    # After the last goal is reached, wait this long (wall clock) for a /goal_pose before the
    # episode ends (0 = end at once, as without ROS 2).
    wait_for_goal_s: float = 0.0
    goal_max_abs_z_m: float = 0.5  # a goal's z must be within this of the floor
    # The true pose as a TF frame map -> truth_frame beside the estimate's map -> odom ->
    # base_link (RViz shows the localisation error); "" = not published.
    truth_frame: str = "base_link_true"

    def __post_init__(self) -> None:
        require(0 <= self.domain_id <= 232, "ros2.domain_id",
                f"must be 0..232 (a DDS domain id), got {self.domain_id}")
        for address in self.peers:
            problem = peer_problem(address)
            require(problem is None, "ros2.peers", f"{problem}")
        for name in ("rate_factor", "wait_for_goal_s", "goal_max_abs_z_m"):
            value = getattr(self, name)
            require(math.isfinite(value) and value >= 0, f"ros2.{name}",
                    f"must be >= 0, got {value}")
        require(math.isfinite(self.map_period_s) and self.map_period_s > 0, "ros2.map_period_s",
                f"must be > 0 s, got {self.map_period_s}")
        require(self.truth_frame not in ("map", "odom", "base_link", "lidar"), "ros2.truth_frame",
                f"must not be one of the estimate's frames, got {self.truth_frame!r}")


@dataclass
class SimConfig:
    """The closed loop: control/scan/replan rates, mapping, stop rules and the simulated world."""

    dt: float = 0.1  # s, control period (10 Hz, the paper's MPC rate)
    time_limit_s: float = 120.0  # per episode (all goals); the corridor takes ~30 s at 0.4 m/s
    # Give the planner and the MPC the whole true map (a prior SLAM map) instead of mapping.
    map_known: bool = False
    # Global replanning: every replan_period_s, and at once when the mapper marks an obstacle on
    # the current path (within the inflated footprint) or the controller asks for it.
    replan_period_s: float = 2.0
    replan_on_blocked: bool = True
    min_replan_interval_s: float = 0.5
    # The A* path is checked against newly seen obstacles this far ahead of the chair.
    blocked_check_distance_m: float = 4.0
    # Scans per control step (the RS-Helios turns at 10 Hz = once per control step).
    scan_every: int = 1
    # Local mapping/SDF window (square, centred on the chair): only this part of the map is
    # updated per scan and handed to the MPC, so per-step work is independent of the map size.
    # Must cover the MPC's horizon reach (0.4 m/s x 3 s = 1.2 m) plus the footprint (0.8 m)
    # from anywhere within sdf_recentre_m of the window's centre: 6 m leaves >= 2.25 m.
    local_window_m: float = 6.0
    # The MPC gets the SDF of the known map in that window; it is recomputed when the chair is
    # farther than sdf_recentre_m from the window's centre (so >= local_window_m / 2 -
    # sdf_recentre_m of map around the chair in every direction) or obstacles changed within
    # that distance of the chair.
    sdf_recentre_m: float = 0.75
    # Safe-stop rules. The controller's own STATUS_STOPPED ends the episode at once; the loop also
    # stops safely when no global path exists for no_path_timeout_s, or when the chair made less
    # than stall_distance_m progress in stall_timeout_s (stuck without a controller verdict).
    no_path_timeout_s: float = 5.0
    stall_timeout_s: float = 20.0
    stall_distance_m: float = 0.05
    # In a goal sequence, a goal the chair gives up on (controller safe stop after recovery, no
    # path, no progress) is skipped and the next goal sent, as the paper's user did when a goal
    # fell inside a wall; the last goal's failure ends the episode (safe_stop). Skipped goals
    # are listed in the summary (goals_skipped).
    skip_unreachable_goals: bool = True
    # Recovery: after the controller's safe_stop the loop re-sends the goal (reset + replan) up to
    # this many times before giving up, as the paper's "a new goal restarts the motion".
    recovery_attempts: int = 1
    # Clearance is computed exactly within this distance of the footprint; farther obstacles
    # report this value (so min_clearance_m is capped at it).
    clearance_window_m: float = 0.6
    # A person touching the chair counts as a collision only if the chair moves faster than this.
    person_contact_speed: float = 0.02  # m/s
    # Seeded perturbation of the start pose (the paper's trials vary the initial pose): Gaussian
    # std in x/y [m] and heading [rad]; draws that collide are redrawn. 0 = the exact start.
    start_noise_xy: float = 0.0
    start_noise_theta: float = 0.0
    # A goal whose footprint is in collision on the true map is an input error, unless the
    # planner's start_goal_policy is nearest_free: then it moves (same heading, within
    # planner.nearest_free_radius_m) to the nearest collision-free position whose covering
    # circles (the local controllers' chair model) keep this much clearance, and the events
    # say so (jaxwheel.sim.endpoints). Measured on paper_corridor with goal=[4.9,1.7,0] (in the
    # corridor's wall): at 0.05 m (the MPC's safety_margin) the MPC safe-stopped 0.3 rad short
    # of the goal heading beside the wall; at 0.10 and 0.15 m it reached the goal.
    moved_goal_clearance_m: float = 0.10
    # Pad maps to multiples of this many cells so maps of similar size share compiled functions.
    shape_bucket: int = 64
    goal_tolerance: GoalToleranceConfig = field(default_factory=GoalToleranceConfig)
    chair: ChairConfig = field(default_factory=ChairConfig)
    lidar: LidarConfig = field(default_factory=LidarConfig)
    body: BodyConfig = field(default_factory=BodyConfig)
    mapper: MapperConfig = field(default_factory=MapperConfig)
    comfort: ComfortConfig = field(default_factory=ComfortConfig)  # summary's comfort metrics
    disturbances: list[DisturbanceZone] = field(default_factory=list)
    people: list[PedestrianConfig] = field(default_factory=list)
    # The pose the mapper, the planner and the controller use: "lidar" (default, the paper's
    # chair) = KISS-ICP LiDAR odometry on the cloud with wheel odometry as its initial guess
    # (jaxwheel.sim.localization, tuned by sim.localizer); "true" = the chair's own estimate
    # (sim.chair.localization: the true pose + white noise, or dead reckoning), for ablations
    # and fast sweeps (~1.3 ms of CPU a step less with the planar scan, ~6 with the RS-Helios).
    localization: str = "lidar"
    localizer: LocalizerConfig = field(default_factory=LocalizerConfig)
    ros2: SimRos2Config = field(default_factory=SimRos2Config)  # live ROS 2 topics (off)

    def __post_init__(self) -> None:
        require(math.isfinite(self.dt) and self.dt > 0, "dt", f"must be > 0 s, got {self.dt}")
        require(
            math.isfinite(self.time_limit_s) and self.time_limit_s > 0,
            "time_limit_s",
            f"must be > 0 s, got {self.time_limit_s}",
        )
        require(self.replan_period_s > 0, "replan_period_s", f"must be > 0 s, got {self.replan_period_s}")
        require(self.min_replan_interval_s >= 0, "min_replan_interval_s", "must be >= 0 s")
        require(self.scan_every >= 1, "scan_every", f"must be >= 1, got {self.scan_every}")
        require(
            0 <= self.sdf_recentre_m < 0.5 * self.local_window_m,
            "sdf_recentre_m",
            f"must be in [0, local_window_m / 2), got {self.sdf_recentre_m}",
        )
        require(self.local_window_m > 1.0, "local_window_m", f"must be > 1 m, got {self.local_window_m}")
        require(self.blocked_check_distance_m >= 0, "blocked_check_distance_m", "must be >= 0 m")
        require(self.no_path_timeout_s >= 0, "no_path_timeout_s", "must be >= 0 s")
        require(self.stall_timeout_s > 0, "stall_timeout_s", f"must be > 0 s, got {self.stall_timeout_s}")
        require(self.stall_distance_m >= 0, "stall_distance_m", "must be >= 0 m")
        require(self.recovery_attempts >= 0, "recovery_attempts", "must be >= 0")
        require(self.clearance_window_m > 0, "clearance_window_m", "must be > 0 m")
        require(self.person_contact_speed >= 0, "person_contact_speed", "must be >= 0 m/s")
        require(self.start_noise_xy >= 0, "start_noise_xy", f"must be >= 0 m, got {self.start_noise_xy}")
        require(
            self.start_noise_theta >= 0,
            "start_noise_theta",
            f"must be >= 0 rad, got {self.start_noise_theta}",
        )
        require(
            math.isfinite(self.moved_goal_clearance_m) and self.moved_goal_clearance_m >= 0,
            "moved_goal_clearance_m",
            f"must be >= 0 m, got {self.moved_goal_clearance_m}",
        )
        require(self.shape_bucket >= 1, "shape_bucket", f"must be >= 1, got {self.shape_bucket}")
        self.localization = normalize_mode(self.localization)


CONFIG_SCHEMAS = {"sim": SimConfig}
