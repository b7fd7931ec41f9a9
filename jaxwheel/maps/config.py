"""Config schemas of the map layer: map source, costmap inflation, simulated LiDAR, mapper.

Only ``map`` is a top-level Hydra group; the planner and simulator groups nest
:class:`CostmapConfig`, :class:`LidarConfig` and :class:`MapperConfig`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional

from jaxwheel.errors import require

UNKNOWN_POLICIES = ("free", "lethal", "unknown")


@dataclass
class MapConfig:
    """Where the map comes from.

    ``path``: a ROS map_server YAML file, or None to start from an all-unknown map of
    ``unknown_size`` metres at ``unknown_resolution`` (the mapping-from-scratch case).
    """

    path: Optional[str] = None  # noqa: UP045 (OmegaConf needs Optional, not X | None)
    unknown_size: tuple[float, float] = (20.0, 20.0)  # (width x, height y) metres
    unknown_resolution: float = 0.05  # m/cell, the resolution of Nav2's shipped maps
    unknown_origin: tuple[float, float, float] = (-10.0, -10.0, 0.0)

    def __post_init__(self) -> None:
        require(
            math.isfinite(self.unknown_resolution) and self.unknown_resolution > 0,
            "unknown_resolution",
            f"must be > 0, got {self.unknown_resolution}",
        )
        require(
            len(self.unknown_size) == 2 and all(s > 0 for s in self.unknown_size),
            "unknown_size",
            f"must be two positive lengths (m), got {list(self.unknown_size)}",
        )
        require(
            len(self.unknown_origin) == 3,
            "unknown_origin",
            f"must be (x, y, yaw), got {list(self.unknown_origin)}",
        )


@dataclass
class CostmapConfig:
    """Nav2 inflation-layer parameters for the wheelchair.

    The chair's footprint (x -0.25..0.735 m, y +-0.277 m around the rear axle) has an inscribed
    radius of 0.25 m and a circumscribed radius of ~0.785 m. Nav2's defaults (0.55 m, factor 10)
    are tuned for small round robots: with them the cost has decayed to ~1 at the chair's
    circumscribed radius. We inflate to 1.0 m (> circumscribed, as Nav2's tuning guide asks for
    non-circular robots) with a gentler decay of 3.0 /m, giving ~51 at the circumscribed radius
    and ~26 at 1 m, so A* paths keep a margin from walls.
    """

    inflation_radius: float = 1.0  # m
    cost_scaling_factor: float = 3.0  # 1/m
    # Unknown cells (-1): "free" = optimistic (plan through unexplored space, the mapping case),
    # "lethal" = obstacles (inflated like walls), "unknown" = Nav2's track_unknown_space: stay 255
    # unless within the inscribed radius of an obstacle (inflate_unknown = false).
    unknown_policy: str = "free"
    # Occupancy (0..100) at or above which a cell is an obstacle. 50 matches
    # OccupancyGrid.occupied_mask and the SDF, so planner and MPC see the same obstacles; on
    # trinary map_server maps (0/100/-1) any value in 1..100 gives the same result.
    lethal_threshold: int = 50

    def __post_init__(self) -> None:
        require(
            math.isfinite(self.inflation_radius) and self.inflation_radius >= 0,
            "inflation_radius",
            f"must be >= 0 m, got {self.inflation_radius}",
        )
        require(
            math.isfinite(self.cost_scaling_factor) and self.cost_scaling_factor >= 0,
            "cost_scaling_factor",
            f"must be >= 0, got {self.cost_scaling_factor}",
        )
        require(
            self.unknown_policy in UNKNOWN_POLICIES,
            "unknown_policy",
            f"must be one of {list(UNKNOWN_POLICIES)}, got {self.unknown_policy!r}",
        )
        require(
            1 <= self.lethal_threshold <= 100,
            "lethal_threshold",
            f"must be in 1..100, got {self.lethal_threshold}",
        )


@dataclass
class HeliosConfig:
    """The simulated RS-Helios 5515 (``sim.lidar.model=helios``; jaxwheel.sim.helios).

    32 rings evenly across -55..+15 deg (the 70 deg vertical field of view; the real sensor's
    rings are not evenly spaced, its finest step is 1.33 deg), 0.2 deg azimuth steps, 10 Hz.
    Indoors we cast 20 m like the planar scan. The range limits and the noise are this
    simulation's assumptions, not the data sheet's.
    """

    rings: int = 32
    elevation_min_deg: float = -55.0
    elevation_max_deg: float = 15.0
    azimuth_step_deg: float = 0.2
    rate_hz: float = 10.0  # frames per second (one per control step at sim.dt = 0.1 s)
    range_min: float = 0.2  # m; nearer returns are NaN rows (the sensor's blind zone)
    range_max: float = 20.0  # m; farther or no hit: NaN rows
    noise_std: float = 0.01  # m, Gaussian noise on each return's range
    # m above the floor; rays up to it return from a ceiling (indoors), null: open sky (NaN).
    ceiling_height: Optional[float] = 2.6  # noqa: UP045 (OmegaConf)
    person_height: float = 1.7  # m, people are upright cylinders this tall

    def __post_init__(self) -> None:
        require(self.rings >= 1, "rings", f"must be >= 1, got {self.rings}")
        require(-90 < self.elevation_min_deg <= self.elevation_max_deg < 90, "elevation_min_deg",
                f"must satisfy -90 < min <= max < 90, got {self.elevation_min_deg}, "
                f"{self.elevation_max_deg}")
        require(0 < self.azimuth_step_deg <= 10, "azimuth_step_deg",
                f"must be in (0, 10] deg, got {self.azimuth_step_deg}")
        require(math.isfinite(self.rate_hz) and self.rate_hz > 0, "rate_hz",
                f"must be > 0 Hz, got {self.rate_hz}")
        require(self.range_min >= 0, "range_min", f"must be >= 0 m, got {self.range_min}")
        require(math.isfinite(self.range_max) and self.range_max > self.range_min, "range_max",
                f"must be finite and > range_min, got {self.range_max}")
        require(self.noise_std >= 0, "noise_std", f"must be >= 0 m, got {self.noise_std}")
        require(self.ceiling_height is None or self.ceiling_height > 0, "ceiling_height",
                f"must be > 0 m or null, got {self.ceiling_height}")
        require(self.person_height > 0, "person_height", f"must be > 0 m, got {self.person_height}")


LIDAR_MODELS = ("planar", "helios")


@dataclass
class LidarConfig:
    """A simulated 2-D scan; defaults follow the chair's RS-Helios 5515 (360 deg, 0.5 deg steps).

    The Helios reaches ~150 m outdoors; indoors we simulate 20 m, which covers every room the
    chair drives in and keeps the ray caster's static size small. The sensor's mount pose is
    the robot's (``robot.lidar_x``, ``lidar_y``, ``lidar_yaw``, relative to base_link): one
    source for the simulator, the chair simulator and the bridge.
    """

    n_beams: int = 720
    fov_deg: float = 360.0
    angle_min_deg: float = -180.0  # angle of beam 0 in the sensor frame
    range_min: float = 0.1  # m; closer returns are invalid (reported as range_min)
    range_max: float = 20.0  # m; beams that hit nothing report exactly range_max
    noise_std: float = 0.01  # m, Gaussian range noise on returns (0 = exact)
    floor_margin: float = 0.05  # m; points below this height are floor, ignored
    max_obstacle_height: float = 1.0  # m; points above the chair (0.945 m high) are ignored
    # The simulator's ray caster: "numba" (jaxwheel.maps.raycast_host, float64, ~0.1-0.4 ms a
    # scan) or "jax" (jaxwheel.maps.lidar.raycast_prepared, float32). Same ranges up to
    # rounding; the range noise is the same JAX draw either way.
    backend: str = "numba"
    # "helios" (the paper's chair): the simulated RS-Helios 5515 (``helios``), its cloud
    # flattened to a scan of these n_beams bins for the mapper (jaxwheel.maps.cloud: ground
    # removal, the floor_margin..max_obstacle_height band, the self-filter); "planar": the 2-D
    # scan above (a Jackal's 2-D laser, fast sweeps: ~2-3 ms of CPU a step less).
    model: str = "helios"
    helios: HeliosConfig = field(default_factory=HeliosConfig)
    # m the self-filter pads the chair's body by: cloud points inside are the chair's own.
    self_filter_margin: float = 0.05
    # m: a flattened bin's obstacle distance is the mean of its obstacle points within this of
    # the nearest one (the nearest of a bin's ~50 noisy returns alone is ~2 sigma short, and the
    # mapper's hit push is tuned for one return; jaxwheel.maps.cloud). 0 = the nearest point.
    cloud_cluster_m: float = 0.05

    def __post_init__(self) -> None:
        require(self.backend in ("numba", "jax"), "backend",
                f"must be 'numba' or 'jax', got {self.backend!r}")
        require(self.model in LIDAR_MODELS, "model",
                f"must be one of {list(LIDAR_MODELS)}, got {self.model!r}")
        require(self.self_filter_margin >= 0, "self_filter_margin",
                f"must be >= 0 m, got {self.self_filter_margin}")
        require(math.isfinite(self.cloud_cluster_m) and self.cloud_cluster_m >= 0,
                "cloud_cluster_m", f"must be >= 0 m, got {self.cloud_cluster_m}")
        require(self.n_beams >= 1, "n_beams", f"must be >= 1, got {self.n_beams}")
        require(0 < self.fov_deg <= 360, "fov_deg", f"must be in (0, 360], got {self.fov_deg}")
        require(self.range_min >= 0, "range_min", f"must be >= 0 m, got {self.range_min}")
        require(
            math.isfinite(self.range_max) and self.range_max > self.range_min,
            "range_max",
            f"must be finite and > range_min, got {self.range_max} <= {self.range_min}",
        )
        require(self.noise_std >= 0, "noise_std", f"must be >= 0 m, got {self.noise_std}")
        require(
            self.max_obstacle_height > self.floor_margin,
            "max_obstacle_height",
            f"must be > floor_margin, got {self.max_obstacle_height} <= {self.floor_margin}",
        )

    @property
    def angle_increment(self) -> float:
        """Radians between beams (a full circle spreads n_beams without repeating 360 deg)."""
        span = math.radians(self.fov_deg)
        if self.fov_deg >= 360.0 or self.n_beams == 1:
            return span / self.n_beams
        return span / (self.n_beams - 1)


@dataclass
class MapperConfig:
    """Log-odds occupancy mapping (OctoMap's sensor model and clamping defaults).

    A hit adds logit(0.7), a miss adds logit(0.4); log-odds are clamped to
    [logit(0.12), logit(0.97)] so the map can still change when the world does.
    A cell is occupied when p >= occupied_prob, free when p <= free_prob, else unknown;
    with these values one hit marks a cell occupied and two misses mark it free.

    ``hit_offset_m``: the hit is the cell the return lands in once pushed ``hit_offset_m``
    into the surface (misses stop at the measured range). A return lies on the face it hit
    (in the simulator exactly on a cell boundary), so with range noise about half the returns
    fall in the free cell in front, and with one hit enough to mark it every observed face
    grew a cell: a 0.65 m door mapped 0.55 m, 608 of 612 face cells of a generated door map
    falsely occupied after 60 scans at sigma 0.01 m. The push (0.02 m = 2 sigma of the
    simulated LiDAR; capped at ``hit_offset_max_cells``, below half a cell, or a one-cell
    wall's returns land behind it) leaves Phi(-offset/sigma) of them in front: 0-2 false cells (0.01 m: 170-198, 0.015 m:
    4-17, 0.024 m no fewer). Its direction is the surface normal from the returns
    ``normal_beams`` to either side within ``normal_max_gap_m`` (at a depth jump: the one
    side that is; no neighbour: along the beam), because pose error moves returns across a
    face seen at a grazing angle, where a push along the beam barely enters the surface:
    scans at a pose jittered like the simulator's localiser (0.01 m, 0.005 rad) left 9-18
    false face cells pushing along the beam, 3-4 along the normal (tests/maps/
    test_mapping_faces.py's door). A hit the push moved into another cell counts only if no
    beam of the scan passed through that cell: at a convex corner (a door jamb) a push can
    leave the corner cell through its side into the free cell beyond. The cost, on surfaces
    off the cell boundaries (ray cast on a 0.01 m map, mapped at 0.05 m): a cell holding only
    0.01 m of obstacle may map free (234 of 612 surface cells at the worst alignment, 1 where
    they hold 0.02 m), so surfaces are at most ~0.01 m optimistic; at 0.024 m cells holding
    0.02 m map free too (35 of 612).
    Measured and rejected: a per-beam model where a miss outweighs a hit (no push; 1-25 false
    face cells, and it cleared true surface cells), and a per-scan majority of hits over
    passes (124-319 of 612 off-boundary surface cells free, those holding 0.02-0.03 m too).
    """

    prob_hit: float = 0.7
    prob_miss: float = 0.4
    prob_prior: float = 0.5
    clamp_min_prob: float = 0.12
    clamp_max_prob: float = 0.97
    occupied_prob: float = 0.65
    free_prob: float = 0.35
    max_range: float = 10.0  # m; beyond this a beam neither clears nor marks (unreliable)
    # m a return is pushed into its surface to find the cell it marks as hit (misses stop at
    # the measured range); the class docstring says why, and how it was chosen.
    hit_offset_m: float = 0.02
    hit_offset_max_cells: float = 0.4  # the push's cap on fine maps, in cells (< 0.5)
    # The push's direction: the surface normal from the returns normal_beams beams to either
    # side that lie within normal_max_gap_m (0: along the beam). (Docstring: why.)
    normal_beams: int = 2
    normal_max_gap_m: float = 0.2
    # The simulator's scan insertion: "numba" (jaxwheel.maps.scan_insertion: in place, each beam
    # walked to its own range, ~0.1-0.5 ms a scan) or "jax" (jaxwheel.maps.mapper: pure, a
    # static number of crossings per beam on a window around the sensor, ~1 ms). Same model.
    backend: str = "numba"

    def __post_init__(self) -> None:
        require(self.backend in ("numba", "jax"), "backend",
                f"must be 'numba' or 'jax', got {self.backend!r}")
        for name in ("prob_hit", "prob_miss", "prob_prior", "clamp_min_prob", "clamp_max_prob"):
            value = getattr(self, name)
            require(0 < value < 1, name, f"must be in (0, 1), got {value}")
        require(self.prob_hit > 0.5, "prob_hit", f"must be > 0.5, got {self.prob_hit}")
        require(self.prob_miss < 0.5, "prob_miss", f"must be < 0.5, got {self.prob_miss}")
        require(
            self.clamp_min_prob < self.prob_prior < self.clamp_max_prob,
            "prob_prior",
            f"must lie strictly between clamp_min_prob and clamp_max_prob, got {self.prob_prior}",
        )
        require(
            self.free_prob < self.occupied_prob,
            "free_prob",
            f"must be < occupied_prob, got {self.free_prob} >= {self.occupied_prob}",
        )
        require(self.max_range > 0, "max_range", f"must be > 0 m, got {self.max_range}")
        require(self.normal_beams >= 0, "normal_beams", f"must be >= 0, got {self.normal_beams}")
        require(
            math.isfinite(self.normal_max_gap_m) and self.normal_max_gap_m > 0,
            "normal_max_gap_m",
            f"must be > 0 m, got {self.normal_max_gap_m}",
        )
        require(
            math.isfinite(self.hit_offset_m) and self.hit_offset_m >= 0,
            "hit_offset_m",
            f"must be >= 0 m, got {self.hit_offset_m}",
        )
        require(
            0 <= self.hit_offset_max_cells < 0.5,
            "hit_offset_max_cells",
            f"must be in [0, 0.5) cells, got {self.hit_offset_max_cells}",
        )


def hit_offset_cells(cfg: MapperConfig, resolution: float) -> float:
    """The push in cells on a map of ``resolution`` m: ``hit_offset_m``, at most
    ``hit_offset_max_cells`` (below half a cell, or a one-cell wall's returns would land behind
    it: on a 0.03 m map the 0.02 m default becomes 0.012 m)."""
    return min(cfg.hit_offset_m / resolution, cfg.hit_offset_max_cells)


CONFIG_SCHEMAS = {"map": MapConfig}
