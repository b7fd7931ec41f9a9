"""Config schemas of the deployment tools (``configs/bridge/*.yaml``) and their loader.

The three console scripts take ``--config FILE.yaml`` plus ``key=value`` overrides (OmegaConf
dotlist syntax, e.g. ``control_rate_hz=50 watchdog.odom_stale_periods=3``). Each YAML starts with
``defaults: [base_<group>, _self_]`` like every config group of the project; the loader merges it
onto the dataclass schema, so unknown keys and wrong types are rejected, and ``__post_init__``
checks ranges, raising :class:`~jaxwheel.errors.ConfigError` naming the field.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any, Optional

from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from jaxwheel.errors import ConfigError, require
from jaxwheel.ros2.network import peer_problem

LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1")
# The shipped bridge configs, package data (jaxwheel/configs/bridge).
CONFIG_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "configs", "bridge")


def _positive(name: str, value: float) -> None:
    require(math.isfinite(value) and value > 0, name, f"must be finite and > 0, got {value}")


def _non_negative(name: str, value: float) -> None:
    require(math.isfinite(value) and value >= 0, name, f"must be finite and >= 0, got {value}")


def _loopback(name: str, host: str) -> None:
    require(host in LOOPBACK_HOSTS, name, f"must be a loopback address {LOOPBACK_HOSTS}, got {host!r}")


def _pose(name: str, value: list[float]) -> None:
    require(len(value) == 3 and all(math.isfinite(float(v)) for v in value), name,
            f"must be [x, y, theta] of finite numbers, got {list(value)}")


@dataclass
class ChairLimits:
    """The simulated chair's own limits (a Model CR in its serial speed mode).

    SET_VELOCITY's protocol range is -500..1500 x 0.004 km/h (-2..6 km/h); the chair clips to
    these limits and ramps towards the commanded speed with these accelerations.
    """

    v_max_forward: float = 1.6667  # m/s (6 km/h)
    v_max_reverse: float = 0.5556  # m/s (2 km/h), as a positive number
    w_max: float = 1.5  # rad/s
    accel_v: float = 1.0  # m/s^2 while speeding up
    decel_v: float = 2.0  # m/s^2 while slowing down (stops are quicker than starts)
    accel_w: float = 2.0  # rad/s^2
    decel_w: float = 4.0

    def __post_init__(self) -> None:
        for name in ("v_max_forward", "v_max_reverse", "w_max", "accel_v", "decel_v", "accel_w",
                     "decel_w"):
            _positive(f"limits.{name}", getattr(self, name))


@dataclass
class SimLidarConfig:
    """The simulator's 2-D LiDAR; the fields of :class:`jaxwheel.maps.config.LidarConfig` (kept
    here so that loading a bridge config does not import JAX: the bridge sets XLA's thread
    options first). Defaults: 360 beams over 360 deg, 10 m, on the chair's left front."""

    n_beams: int = 360
    fov_deg: float = 360.0
    angle_min_deg: float = -180.0
    range_min: float = 0.1
    range_max: float = 10.0
    noise_std: float = 0.01
    # "planar" (these beams) or "helios": the simulated RS-Helios 5515's clouds (issue 20;
    # jaxwheel.sim.helios with sim.lidar.helios's defaults), sent as point-cloud frames.
    model: str = "planar"

    def to_lidar_config(self):
        """The maps package's LidarConfig (validates the values)."""
        from jaxwheel.maps.config import LidarConfig

        return LidarConfig(**{k: getattr(self, k) for k in self.__dataclass_fields__})


@dataclass
class ChairSimConfig:
    """``jaxwheel-chair-sim``: a WHILL Model CR/CR2 on a pseudo-terminal, with a true world."""

    map_yaml: str = ""  # true world (ROS map YAML); "" = an empty square world of empty_world_m
    empty_world_m: float = 20.0
    empty_world_resolution: float = 0.05
    start_pose: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    wheel_radius: float = 0.1325  # WHILL/ros_whill WHILL.h
    tread: float = 0.496
    # Odometry error: the true effective radius of the [right, left] wheel is wheel_radius x
    # (1 + this); the motor angles and speeds the chair reports follow the true wheels, so the
    # bridge's odometry (which integrates with wheel_radius) is off in distance and drifts in
    # heading when the two differ, as an uncalibrated chair's does. [0, 0] = exact odometry.
    wheel_radius_error: list[float] = field(default_factory=lambda: [0.0, 0.0])
    limits: ChairLimits = field(default_factory=ChairLimits)
    physics_rate_hz: float = 200.0  # unicycle integration steps per second
    command_timeout_s: float = 0.3  # no SET_VELOCITY / SET_JOYSTICK for this long -> brake to 0
    speed_filter_tau_s: float = 0.05  # low-pass filter of the reported motor speeds
    start_powered: bool = True
    battery_level: int = 90
    link_path: str = ""  # if set, a symlink to the current pty slave (stable across reconnects)
    scan_host: str = "127.0.0.1"
    scan_port: int = 0  # 0 = pick a free port (printed on stdout)
    scan_rate_hz: float = 10.0
    lidar: SimLidarConfig = field(default_factory=SimLidarConfig)
    seed: int = 0
    corrupt_probability: float = 0.0  # fraction of data frames corrupted (fault injection)
    status_interval_s: float = 0.0  # > 0: print a truth line on stdout this often
    realtime_priority: int = 0  # 1..99: SCHED_FIFO like the chair's own controller; 0 = off

    def __post_init__(self) -> None:
        require(0 <= self.realtime_priority <= 99, "realtime_priority",
                f"must be 0 (off) or 1..99, got {self.realtime_priority}")
        for name in ("empty_world_m", "empty_world_resolution", "wheel_radius", "tread",
                     "physics_rate_hz", "command_timeout_s", "scan_rate_hz"):
            _positive(name, getattr(self, name))
        _non_negative("speed_filter_tau_s", self.speed_filter_tau_s)
        _non_negative("status_interval_s", self.status_interval_s)
        _pose("start_pose", self.start_pose)
        require(len(self.wheel_radius_error) == 2
                and all(-0.5 < float(e) < 0.5 for e in self.wheel_radius_error),
                "wheel_radius_error", "must be [right, left] fractions in (-0.5, 0.5), got "
                f"{list(self.wheel_radius_error)}")
        _loopback("scan_host", self.scan_host)
        require(0 <= self.scan_port <= 65535, "scan_port", f"must be 0..65535, got {self.scan_port}")
        require(0 <= self.battery_level <= 100, "battery_level",
                f"must be 0..100, got {self.battery_level}")
        require(0 <= self.corrupt_probability <= 1, "corrupt_probability",
                f"must be in [0, 1], got {self.corrupt_probability}")


@dataclass
class WatchdogConfig:
    """When the bridge stops the chair (zero velocity at once, reason logged)."""

    odom_stale_periods: float = 3.0  # no new data set 1 for this many control periods
    # no scan for this long; must be > 0 when scan_port is set (every sensor link is watched);
    # unused without a scan link
    scan_stale_s: float = 1.0
    overrun_periods: float = 1.0  # controller latency above this many periods is an overrun
    resume_after_s: float = 0.5  # a fault must be clear this long before motion resumes
    reconnect_interval_s: float = 0.5  # between attempts to reopen the serial port

    def __post_init__(self) -> None:
        _positive("watchdog.odom_stale_periods", self.odom_stale_periods)
        _non_negative("watchdog.scan_stale_s", self.scan_stale_s)
        _positive("watchdog.overrun_periods", self.overrun_periods)
        _non_negative("watchdog.resume_after_s", self.resume_after_s)
        _positive("watchdog.reconnect_interval_s", self.reconnect_interval_s)


@dataclass
class GuardianConfig:
    """The guardian process (:mod:`jaxwheel.bridge.guardian`): stops and releases the chair when
    the bridge dies (its pipe closes) or hangs (no heartbeat from the control loop)."""

    enabled: bool = True
    # A hung bridge: no control tick for this long. Above the development VM's longest measured
    # stalls (~0.1 s of lost vCPU) so that a loaded host does not trip it.
    heartbeat_timeout_s: float = 0.5
    # A heartbeat this late: is the bridge exiting (killed; the kernel closes its pipe only after
    # tearing down its memory, 50-530 ms measured)? Then stop the chair at once.
    dying_check_s: float = 0.1
    retry_s: float = 2.0  # keep trying to open the serial port for this long

    def __post_init__(self) -> None:
        _positive("guardian.heartbeat_timeout_s", self.heartbeat_timeout_s)
        _positive("guardian.dying_check_s", self.dying_check_s)
        _non_negative("guardian.retry_s", self.retry_s)


@dataclass
class BridgeCloudConfig:
    """Point-cloud frames (a 3-D LiDAR) to the mapper's scan (jaxwheel.maps.cloud, the
    simulator's pipeline): ground removal below floor_margin, obstacles up to
    max_obstacle_height, the chair's own points (sim.body's sections + self_filter_margin)
    removed, flattened to n_beams bins over 360 deg from -180 deg. A frame with no usable
    point is dropped (the scan watchdog stops the chair if none comes)."""

    n_beams: int = 720
    floor_margin: float = 0.05
    max_obstacle_height: float = 1.0
    self_filter_margin: float = 0.05
    range_min: float = 0.1
    range_max: float = 20.0
    cluster_m: float = 0.05  # as sim.lidar.cloud_cluster_m (jaxwheel.maps.cloud)

    def __post_init__(self) -> None:
        _non_negative("cloud.cluster_m", self.cluster_m)
        require(self.n_beams >= 1, "cloud.n_beams", f"must be >= 1, got {self.n_beams}")
        require(self.max_obstacle_height > self.floor_margin, "cloud.max_obstacle_height",
                f"must be > floor_margin, got {self.max_obstacle_height}")
        _non_negative("cloud.self_filter_margin", self.self_filter_margin)
        _non_negative("cloud.range_min", self.range_min)
        require(self.range_max > self.range_min, "cloud.range_max",
                f"must be > range_min, got {self.range_max}")


LOCALIZATION_MODES = ("auto", "lidar", "odometry")


@dataclass
class BridgeLocalizationConfig:
    """LiDAR localisation in the planner process (issue 20 item 5): the simulator's
    :class:`jaxwheel.sim.localization.Localizer` (KISS-ICP on each frame, the chair's odometry as
    the initial guess, REP-105 ``map -> odom``); the control loop composes the latest correction
    with the latest odometry. ``mode``: ``auto`` localises on point-cloud frames (a 3-D LiDAR:
    the paper's pipeline, measured in the simulator at ATE RMSE 0.013 m) and maps at the raw
    odometry pose on planar scans (as before: a 2-D scan at the mount height is what KISS-ICP
    did worst on, 0.017-0.030 m, and planar set-ups keep their measured timing); ``lidar``
    localises on either (a planar scan lifted to 3-D points); ``odometry`` never (odom is the
    map frame). The other fields are :class:`~jaxwheel.sim.localization.LocalizerConfig`'s
    (same names and defaults, kept here so that loading a bridge config imports no JAX; its
    wheel-odometry error model is the simulator's and has no place here)."""

    mode: str = "auto"
    voxel_size_m: float = 0.2
    max_points_per_voxel: int = 20
    max_range_m: float = 20.0
    fixed_threshold_m: Optional[float] = 0.05  # noqa: UP045 (OmegaConf)
    initial_threshold_m: float = 2.0
    min_motion_m: float = 0.1
    max_iterations: int = 500
    convergence: float = 1e-4
    threads: int = 1
    self_filter_margin_m: float = 0.05
    height_band_m: list[float] = field(default_factory=lambda: [0.1, 2.0])
    flatten: bool = True
    downsample: str = "shuffle"
    max_jump_m: float = 0.25  # a correction farther than this from odometry's guess: rejected
    max_jump_rad: float = 0.2
    min_points: int = 30
    # a registration with less of the frame on the map than this fraction failed: rejected
    min_overlap: float = 0.3
    max_fallback_s: float = 2.0  # rejected frames this long in a row: lost, the chair stops

    def __post_init__(self) -> None:
        # LocalizerConfig's own checks run in the planner process (jaxwheel.sim imports JAX,
        # which the bridge configures first); these are the same, at start-up.
        require(self.mode in LOCALIZATION_MODES, "localization.mode",
                f"must be one of {list(LOCALIZATION_MODES)}, got {self.mode!r}")
        for name in ("voxel_size_m", "max_range_m", "initial_threshold_m", "convergence",
                     "max_jump_m", "max_jump_rad", "max_fallback_s"):
            _positive(f"localization.{name}", getattr(self, name))
        _non_negative("localization.min_motion_m", self.min_motion_m)
        _non_negative("localization.self_filter_margin_m", self.self_filter_margin_m)
        for name in ("max_points_per_voxel", "max_iterations", "min_points"):
            require(getattr(self, name) >= 1, f"localization.{name}",
                    f"must be >= 1, got {getattr(self, name)}")
        require(self.threads >= 0, "localization.threads", f"must be >= 0, got {self.threads}")
        require(self.fixed_threshold_m is None or self.fixed_threshold_m > 0,
                "localization.fixed_threshold_m", f"must be > 0 m or null, got "
                f"{self.fixed_threshold_m}")
        band = list(self.height_band_m)
        require(len(band) == 2 and band[0] < band[1], "localization.height_band_m",
                f"must be [z_min, z_max] with z_min < z_max (m), got {band}")
        require(0 <= self.min_overlap <= 1, "localization.min_overlap",
                f"must be in [0, 1], got {self.min_overlap}")
        require(self.downsample in ("shuffle", "first"), "localization.downsample",
                f"must be 'shuffle' or 'first', got {self.downsample!r}")

    def localizer_fields(self) -> dict:
        """LocalizerConfig's keyword arguments (the planner process builds it)."""
        kw = {k: getattr(self, k) for k in self.__dataclass_fields__ if k != "mode"}
        kw["height_band_m"] = tuple(float(v) for v in kw["height_band_m"])
        return kw

    def localizes(self, cloud: bool) -> bool:
        """Whether frames of this kind (a point cloud, or a planar scan) are localised on."""
        return self.mode == "lidar" or (self.mode == "auto" and cloud)


ROS2_SENSORS = ("scan", "points", "none")


@dataclass
class BridgeRos2Config:
    """ROS 2 over DDS (issue 22; jaxwheel.ros2, cyclonedds, no ROS installation): the bridge's
    inputs and what it publishes, on its own thread (jaxwheel.bridge.ros2_node), never the
    control thread's. Topic names are ROS names (``/scan``: DDS topic ``rt/scan``); "" turns a
    topic off. Off by default: without it the bridge behaves as before."""

    enabled: bool = False
    domain_id: int = 0  # ROS_DOMAIN_ID
    interface: str = ""  # the network interface (name or address) DDS uses; "" = cyclonedds' pick
    # Unicast discovery peers (addresses or host names, optionally :port) for networks without
    # multicast (Wi-Fi, VPNs): the ROS side's cyclonedds config lists this host back.
    peers: list[str] = field(default_factory=list)
    # The sensor input: "scan" (sensor_msgs/LaserScan on scan_topic), "points" (PointCloud2 on
    # points_topic, a 3-D LiDAR's frames: the scan socket's cloud path) or "none" (scan_port).
    sensor: str = "scan"
    scan_topic: str = "/scan"
    points_topic: str = "/points"
    # Published from the bridge's odometry; with cmd_vel_out it is the odometry input instead.
    odom_topic: str = "/odom"
    goal_topic: str = "/goal_pose"  # geometry_msgs/PoseStamped (RViz "2D Goal Pose", Foxglove)
    # true: a ROS WHILL driver owns the serial port; the bridge publishes geometry_msgs/Twist on
    # cmd_vel_topic instead of driving the serial link, and takes odometry from odom_topic.
    cmd_vel_out: bool = False
    cmd_vel_topic: str = "/cmd_vel"
    map_topic: str = "/map"  # nav_msgs/OccupancyGrid, on change (latched)
    plan_topic: str = "/plan"  # nav_msgs/Path
    local_plan_topic: str = "/local_plan"  # nav_msgs/Path: the MPC's prediction
    via_points_topic: str = "/via_points"  # geometry_msgs/PoseArray
    diagnostics_topic: str = "/diagnostics"  # diagnostic_msgs/DiagnosticArray
    map_frame: str = "map"
    odom_frame: str = "odom"
    base_frame: str = "base_link"
    lidar_frame: str = "lidar"
    poll_rate_hz: float = 100.0  # the ROS 2 thread takes new input samples this often
    publish_rate_hz: float = 20.0  # /tf, /odom, /local_plan, /via_points
    diagnostics_rate_hz: float = 1.0
    # Goals are taken at most this often; within the interval the latest one wins (a 1 kHz
    # flood of goals replans at most 1 / goal_min_interval_s times a second).
    goal_min_interval_s: float = 0.2
    # A goal in another frame than map_frame is refused unless it is odom_frame (map -> odom
    # is the bridge's own transform); the goal's z must be within this of 0 (m).
    goal_max_abs_z_m: float = 0.5

    def __post_init__(self) -> None:
        require(0 <= self.domain_id <= 232, "ros2.domain_id",
                f"must be 0..232 (a DDS domain id), got {self.domain_id}")
        require(self.sensor in ROS2_SENSORS, "ros2.sensor",
                f"must be one of {list(ROS2_SENSORS)}, got {self.sensor!r}")
        for address in self.peers:
            problem = peer_problem(address)
            require(problem is None, "ros2.peers", f"{problem}")
        for name in ("poll_rate_hz", "publish_rate_hz", "diagnostics_rate_hz"):
            _positive(f"ros2.{name}", getattr(self, name))
        _non_negative("ros2.goal_min_interval_s", self.goal_min_interval_s)
        _non_negative("ros2.goal_max_abs_z_m", self.goal_max_abs_z_m)
        for name in self.__dataclass_fields__:
            if name.endswith("_topic"):
                topic = getattr(self, name)
                require(topic == "" or (topic.startswith("/") and " " not in topic),
                        f"ros2.{name}", f"must be a ROS topic name like /scan (or \"\" for "
                        f"off), got {topic!r}")
        for name in ("map_frame", "odom_frame", "base_frame", "lidar_frame"):
            require(bool(getattr(self, name)), f"ros2.{name}", "must not be empty")
        if self.sensor != "none":
            topic = self.scan_topic if self.sensor == "scan" else self.points_topic
            require(bool(topic), f"ros2.{self.sensor}_topic",
                    f"must be set with ros2.sensor={self.sensor}")
        if self.cmd_vel_out:
            require(bool(self.cmd_vel_topic), "ros2.cmd_vel_topic", "must be set with cmd_vel_out")
            require(bool(self.odom_topic), "ros2.odom_topic",
                    "must be set with cmd_vel_out (the driver's odometry is the bridge's)")

    @property
    def sensor_input(self) -> bool:
        """Whether scans come over ROS 2 (then the scans watchdog watches them)."""
        return self.enabled and self.sensor != "none"


@dataclass
class BridgeMapConfig:
    """The bridge's own map, built from scans (an unknown world), or a prior map file."""

    prior_map_yaml: str = ""  # a ROS map to start from ("" = all unknown)
    width_m: float = 12.0
    height_m: float = 12.0
    resolution: float = 0.05
    origin: list[float] = field(default_factory=lambda: [-6.0, -6.0, 0.0])

    def __post_init__(self) -> None:
        for name in ("width_m", "height_m", "resolution"):
            _positive(f"map.{name}", getattr(self, name))
        _pose("map.origin", self.origin)


@dataclass
class BridgeConfig:
    """``jaxwheel-bridge``: the exported controller driving a chair over a serial port."""

    port: str = ""  # serial device or the simulator's pty (or its link_path)
    artifact: str = ""  # directory written by jaxwheel-export
    control_rate_hz: float = 20.0
    stream_interval_ms: int = 20  # data set 1 interval requested from the chair
    # A data set 1 whose wheel travel since the last exceeds this speed (m/s; the CR2 tops out at
    # 6 km/h = 1.7 m/s) is a corrupt frame that passed the 8-bit checksum: not integrated.
    odometry_max_wheel_speed_mps: float = 2.5
    serial_timeout_s: float = 0.02  # read timeout of the serial reader thread
    frame_stale_s: float = 0.1  # a partial frame older than this is dropped as truncated
    plan_rate_hz: float = 2.0  # mapping + A* replanning, off the control thread
    # m of a heading-aware final manoeuvre ahead of the chair checked for new obstacles: only
    # then is a manoeuvre being driven replanned (planner_worker.ManoeuvreKeeper)
    blocked_check_m: float = 4.0
    scan_host: str = "127.0.0.1"
    scan_port: int = 0  # 0 = no scans; else watchdog.scan_stale_s must be > 0
    cloud: BridgeCloudConfig = field(default_factory=BridgeCloudConfig)  # point-cloud frames
    localization: BridgeLocalizationConfig = field(default_factory=BridgeLocalizationConfig)
    initial_pose: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # odometry start
    goal: list[float] = field(default_factory=list)  # [x, y, theta] in the odom frame
    goal_host: str = "127.0.0.1"
    goal_port: int = 0  # UDP port for JSON goals; 0 = none
    planner_yaml: str = ""  # configs/planner/*.yaml for A* + inflation; "" = schema defaults
    # A goal whose footprint collides on the bridge's map is moved (planner.start_goal_policy
    # nearest_free, within planner.nearest_free_radius_m) to the nearest pose whose covering
    # circles keep this clearance (m), or refused (policy error); either is an event. As the
    # simulator's sim.moved_goal_clearance_m (jaxwheel.sim.endpoints).
    moved_goal_clearance_m: float = 0.10
    # The chair's own behaviour when the serial link is down (no command reaches it): it keeps
    # the last command for chair_command_timeout_s, then brakes at chair_decel_mps2 (the
    # simulator's command_timeout_s and limits.decel_v; measure them on the real chair). They
    # bound the wheel travel during an outage: below half a wheel turn the motor angles after it
    # tell the travel exactly and odometry integrates it, else the pose is flagged uncertain.
    chair_command_timeout_s: float = 0.3
    chair_decel_mps2: float = 2.0
    watchdog: WatchdogConfig = field(default_factory=WatchdogConfig)
    map: BridgeMapConfig = field(default_factory=BridgeMapConfig)
    # rosbag2 (MCAP) directory; "" = no bag. Never written over: if it exists the run writes
    # <bag_path>_1, _2, ... (printed as the "logs" event on stdout)
    bag_path: str = ""
    bag_split_s: float = 30.0  # the bag is complete files of this many seconds (a kill loses <= 1)
    bag_flush_s: float = 1.0  # the file in progress is flushed this often (jaxwheel-bag-repair)
    stats_path: str = ""  # stats JSON ("" = none); an existing file -> <stem>_1.json, ...
    stats_flush_s: float = 5.0  # stats rewritten (atomically) this often while running, and at exit
    guardian: GuardianConfig = field(default_factory=GuardianConfig)
    ros2: BridgeRos2Config = field(default_factory=BridgeRos2Config)  # ROS 2 topics over DDS
    max_run_s: float = 0.0  # stop and exit after this long (0 = run until SIGINT/SIGTERM)
    exit_on_arrival: bool = False
    debug_controller_delay_s: float = 0.0  # artificial extra latency per step (overrun test)
    status_interval_s: float = 0.0  # > 0: print a JSON status line on stdout this often
    switch_interval_s: float = 0.0005  # sys.setswitchinterval: the control thread waits less
    xla_threads: int = 1  # XLA intra-op threads (programs run on XLA's own runtime threads)
    # 1..99: SCHED_FIFO for the control path (CAP_SYS_NICE); 0 = off (default: on this 2-core VM
    # it starved the chair simulator and planner: 69 vs 2 deadline misses in 20 s at 20 Hz)
    realtime_priority: int = 0
    cpu_async_dispatch: bool = True  # JAX default; False dispatches synchronously
    startup_timeout_s: float = 30.0  # give up if the chair has not answered by then
    startup_nice: int = -10  # nice value while starting (bridge + planner; needs CAP_SYS_NICE)
    planner_nice: int = 10  # the planner process's nice value after its first plan
    # While the loop runs: nice of the control path (control thread, serial reader, XLA's
    # runtime threads, which run the exported program) and of the bridge's session (scheduler
    # autogroup); the other bridge threads go back to their nice from before start-up.
    # 0 = normal priority. Needs CAP_SYS_NICE (refused: logged, normal priority).
    loop_nice: int = -10
    gc_freeze: bool = True  # after start-up: collect once, then gc.freeze() the long-lived heap
    slow_cycle_fraction: float = 0.5  # ticks whose command went out later than this many
    #                                  periods after their scheduled start are logged in the stats

    def __post_init__(self) -> None:
        for name in ("control_rate_hz", "serial_timeout_s", "frame_stale_s", "plan_rate_hz",
                     "switch_interval_s", "startup_timeout_s", "slow_cycle_fraction"):
            _positive(name, getattr(self, name))
        for name in ("startup_nice", "planner_nice", "loop_nice"):
            require(-20 <= getattr(self, name) <= 19, name,
                    f"must be -20..19, got {getattr(self, name)}")
        _positive("odometry_max_wheel_speed_mps", self.odometry_max_wheel_speed_mps)
        require(10 <= self.stream_interval_ms <= 65535, "stream_interval_ms",
                f"must be 10..65535 (protocol), got {self.stream_interval_ms}")
        _non_negative("max_run_s", self.max_run_s)
        for name in ("bag_split_s", "bag_flush_s", "stats_flush_s"):
            _positive(name, getattr(self, name))
        _non_negative("blocked_check_m", self.blocked_check_m)
        _non_negative("debug_controller_delay_s", self.debug_controller_delay_s)
        _non_negative("status_interval_s", self.status_interval_s)
        _loopback("scan_host", self.scan_host)
        _loopback("goal_host", self.goal_host)
        require(self.xla_threads >= 1, "xla_threads", f"must be >= 1, got {self.xla_threads}")
        require(0 <= self.realtime_priority <= 99, "realtime_priority",
                f"must be 0 (off) or 1..99, got {self.realtime_priority}")
        _pose("initial_pose", self.initial_pose)
        if self.goal:
            from jaxwheel.bridge.inputs import GoalError, parse_goal

            try:
                parse_goal(list(self.goal), self.map_bounds)
            except GoalError as exc:
                raise ConfigError(f"goal: {exc}") from None
        require(0 <= self.scan_port <= 65535, "scan_port", f"must be 0..65535, got {self.scan_port}")
        require(not (self.scan_port and self.ros2.sensor_input), "ros2.sensor",
                f"must be none with scan_port={self.scan_port} (one sensor input: the scan "
                f"socket or ROS 2), got {self.ros2.sensor!r}")
        require(not (self.ros2.enabled and self.ros2.cmd_vel_out and self.port), "port",
                f"must be empty with ros2.cmd_vel_out=true (the ROS WHILL driver owns the "
                f"serial port; the bridge publishes /cmd_vel), got {self.port!r}")
        require(not self.ros2.sensor_input or self.watchdog.scan_stale_s > 0,
                "watchdog.scan_stale_s", "must be > 0 with ros2.sensor="
                f"{self.ros2.sensor} (a sensor link needs a staleness bound), got "
                f"{self.watchdog.scan_stale_s}")
        require(self.scan_port == 0 or self.watchdog.scan_stale_s > 0, "watchdog.scan_stale_s",
                f"must be > 0 with scan_port={self.scan_port} (a sensor link needs a staleness "
                f"bound: the chair must not drive on a stale map), got {self.watchdog.scan_stale_s}")
        _non_negative("moved_goal_clearance_m", self.moved_goal_clearance_m)
        _positive("chair_command_timeout_s", self.chair_command_timeout_s)
        _positive("chair_decel_mps2", self.chair_decel_mps2)

    @property
    def period_s(self) -> float:
        return 1.0 / self.control_rate_hz

    @property
    def scans_watched(self) -> bool:
        """A sensor link (the scan socket or ROS 2 scans) whose staleness stops the chair."""
        return self.scan_port > 0 or self.ros2.sensor_input

    @property
    def map_bounds(self):
        """The map's extent (:class:`jaxwheel.bridge.inputs.MapBounds`): goals must lie in it."""
        from jaxwheel.bridge.inputs import MapBounds

        m = self.map
        return MapBounds(tuple(float(v) for v in m.origin), m.width_m, m.height_m)

    @property
    def map_shape(self) -> tuple[int, int]:
        """(rows, cols) of the bridge's map = the exported controller's SDF shape."""
        m = self.map
        return (int(round(m.height_m / m.resolution)), int(round(m.width_m / m.resolution)))


@dataclass
class ExportConfig:
    """``jaxwheel-export``: what the exported controller step is specialised to."""

    out_dir: str = "deploy_artifact"
    controller_yaml: str = ""  # configs/controller/*.yaml; "" = the schema defaults
    controller_overrides: list[str] = field(default_factory=list)  # e.g. ["solver.n_samples=64"]
    robot_yaml: str = ""  # configs/robot/*.yaml; "" = the schema defaults
    control_rate_hz: float = 20.0  # the bridge's period enters the controller's braking law
    sdf_shape: list[int] = field(default_factory=lambda: [240, 240])  # = bridge map cells (rows, cols)
    platforms: list[str] = field(default_factory=lambda: ["cpu"])
    warm_cache: bool = True  # compile once into the artifact's XLA cache (fast bridge start-up)
    xla_threads: int = 1  # must equal the bridge's xla_threads: XLA flags are part of the cache key

    def __post_init__(self) -> None:
        require(len(self.sdf_shape) == 2 and all(int(s) >= 2 for s in self.sdf_shape), "sdf_shape",
                f"must be [rows, cols] with each >= 2, got {list(self.sdf_shape)}")
        _positive("control_rate_hz", self.control_rate_hz)
        require(len(self.platforms) >= 1, "platforms", "must name at least one platform")
        require(self.xla_threads >= 1, "xla_threads", f"must be >= 1, got {self.xla_threads}")


CONFIG_SCHEMAS = {"bridge": BridgeConfig, "chair_sim": ChairSimConfig, "export": ExportConfig}


def load_config(schema: type, path: str | None = None, overrides: list[str] | None = None) -> Any:
    """YAML file (optional) + ``key=value`` overrides merged onto ``schema``; validated dataclass."""
    try:
        node = OmegaConf.structured(schema)
        if path:
            if not os.path.isfile(path):
                raise ConfigError(f"{path}: config file not found")
            loaded = OmegaConf.load(path)
            if "defaults" in loaded:
                loaded.pop("defaults")
            node = OmegaConf.merge(node, loaded)
        if overrides:
            node = OmegaConf.merge(node, OmegaConf.from_dotlist(list(overrides)))
        return OmegaConf.to_object(node)
    except OmegaConfBaseException as exc:
        raise ConfigError(_one_line(exc, path or schema.__name__)) from None


def _one_line(exc: OmegaConfBaseException, where: str) -> str:
    """OmegaConf's error as one line naming the field (its message has the key on another)."""
    text = str(exc.msg if hasattr(exc, "msg") else exc).splitlines()[0].rstrip(".")
    key = getattr(exc, "full_key", None)
    return f"{key}: {text} (in {where} or an override)" if key else f"{where}: {text}"


def schema_object(schema: type, node: Any, group: str) -> Any:
    """``node`` (a dict or DictConfig, e.g. a manifest's ``controller`` section) validated against
    ``schema`` like :func:`jaxwheel.config.to_object` does for ``group``, without its registry:
    that imports every package's config module (the planner's numba, the simulator), ~0.2 s on
    the bridge's start-up path for two schemas it already knows."""
    try:
        if isinstance(node, schema):
            return node
        return OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(schema), node))
    except OmegaConfBaseException as exc:
        raise ConfigError(f"{group}: {exc.msg if hasattr(exc, 'msg') else exc}") from None
    except ConfigError as exc:
        raise ConfigError(f"{group}.{exc}") from None


def default_config_path(name: str) -> str:
    return os.path.join(CONFIG_DIR, f"{name}.yaml")
