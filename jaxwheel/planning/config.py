"""Config schema of the global planner (Hydra group ``planner``)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from jaxwheel.errors import require
from jaxwheel.maps.config import CostmapConfig
from jaxwheel.planning.astar import DEFAULT_HEURISTIC, HEURISTICS

START_GOAL_POLICIES = ("error", "nearest_free")


@dataclass
class PathSmoothingConfig:
    """Post-processing of the A* cell path (jaxwheel.planning.path).

    1. Cost-aware shortcut: a straight segment replaces a stretch of the raw path when it crosses
       no lethal or inscribed cell and its traversal cost (integrated along the segment) is at
       most ``1 + shortcut_cost_rtol`` times that of the stretch, so smoothing never trades the
       inflation margin for length.
    2. Gradient smoothing (data term ``weight_data``, smoothness term ``weight_smooth``) of the
       densely resampled polyline for ``iterations`` sweeps; a point that would leave free space
       is kept where it was.

    ``string_pull``: then clearance-keeping string pulling (jaxwheel.planning.string_pull) of
    the smoothed path's stretches between narrow-passage manoeuvres (after the passage search;
    the manoeuvres stay): a straight segment (at most ``shortcut_max_length_m``) replaces a
    stretch when it touches no impassable cell and keeps, from the impassable cells, at least
    the smaller of the stretch's own smallest distance and ``string_pull_clearance_m`` (inf:
    never closer than the smoothed path), so A*'s staircases (diagonal, straight, diagonal
    across a corridor) become one rise. Off by default (issue 24, docs/comfort.md).
    """

    shortcut: bool = True
    string_pull: bool = False
    string_pull_clearance_m: float = 0.25
    shortcut_cost_rtol: float = 0.0  # 0: a shortcut must not cost more than the cells it replaces
    shortcut_max_length_m: float = 5.0  # longest straight segment tried (bounds the work)
    iterations: int = 50
    weight_data: float = 0.1  # pull toward the shortcut polyline
    weight_smooth: float = 0.3  # pull toward the neighbours' midpoint
    check_step_cells: float = 0.25  # collision-check samples per segment, in cells

    def __post_init__(self) -> None:
        require(self.shortcut_cost_rtol >= 0, "shortcut_cost_rtol",
                f"must be >= 0, got {self.shortcut_cost_rtol}")
        require(self.shortcut_max_length_m > 0, "shortcut_max_length_m",
                f"must be > 0 m, got {self.shortcut_max_length_m}")
        require(self.string_pull_clearance_m >= 0, "string_pull_clearance_m",
                f"must be >= 0 m (inf: the unpulled path's own), got {self.string_pull_clearance_m}")
        require(self.iterations >= 0, "iterations", f"must be >= 0, got {self.iterations}")
        require(0 <= self.weight_data <= 1, "weight_data",
                f"must be in [0, 1], got {self.weight_data}")
        # Jacobi-style updates stay stable for weight_smooth <= 0.5.
        require(0 <= self.weight_smooth <= 0.5, "weight_smooth",
                f"must be in [0, 0.5], got {self.weight_smooth}")
        require(0 < self.check_step_cells <= 1, "check_step_cells",
                f"must be in (0, 1], got {self.check_step_cells}")


@dataclass
class ApproachConfig:
    """Heading-aware final approach (jaxwheel.planning.approach).

    Triggered only when "arrive on the A* path, then turn in place to the goal heading" is not
    collision-free (the footprint's rotation sweep at the goal violates the clearance). Then a
    small Hybrid-A* in (x, y, theta) searches from the goal pose backwards over forward and
    reverse arcs and in-place rotations until it meets the chair's current pose or a pose of the
    A* path (heading = path tangent, i.e. where the chair arrives driving forward along it); the
    path handed to the controller is the A* path up to there, then that manoeuvre.

    Every pose is checked in the MPC's own measure, the footprint's covering circles on the
    signed distance field of the costmap's lethal cells (unknown cells count as free when
    ``planner.allow_unknown``), which must keep ``clearance_m``, relaxed near the goal to
    ``min(clearance_m, floor + goal_clearance_slope * distance)`` with floor =
    ``min(goal_min_clearance_m, the goal pose's own clearance)``; and the exact footprint
    rectangle must not touch an obstacle cell (the simulator's collision rule).
    Cost: arc length (x ``reverse_penalty`` when driven backwards) + ``switch_penalty_m`` per
    change of driving direction + ``rotation_cost_m_per_rad`` per radian turned in place, each
    raised where the clearance is below ``preferred_clearance_m``.
    """

    enabled: bool = True
    search_radius_m: float = 3.0  # half-size of the square searched around the goal
    xy_resolution_m: float = 0.1  # lattice cell of the search (closed set)
    heading_bins: int = 72  # 5 degree heading cells
    primitive_length_m: float = 0.2  # arc length of one motion primitive
    max_curvature: float = 1.0  # 1/m; at the reverse limit 0.2 m/s that is w = 0.2 rad/s
    n_curvatures: int = 5  # odd: -max .. 0 .. +max, straight included
    reverse: bool = True  # allow driving backwards (never for a robot with v_min >= 0)
    rotate_in_place: bool = True  # allow in-place rotations where collision-free
    rotation_step_bins: int = 3  # heading cells per rotation primitive (15 degrees)
    reverse_penalty: float = 1.5  # cost multiplier of backward arc length (slower, no view)
    switch_penalty_m: float = 0.5  # stop-and-go at a change of driving direction
    rotation_cost_m_per_rad: float = 0.5  # in-place turning (a 180 degree turn ~ 1.6 m)
    # Room is preferred: a primitive whose clearance c is below preferred_clearance_m costs
    # (1 + clearance_weight * (1 - c / preferred_clearance_m)) times as much (plans that hug
    # obstacles at the minimum leave the controller no slack).
    preferred_clearance_m: float = 0.3
    clearance_weight: float = 1.0
    # Arcs and rotations below the preferred clearance cost (1 + turn_clearance_weight * ...)
    # more again (0 here; the narrow-passage search aligns the chair before a door with it).
    turn_clearance_weight: float = 0.0
    # Heuristic: false = straight-line distance to the nearest join pose; true = the 2-D
    # obstacle-aware distance on the lattice (walls between the goal and the joins make the
    # straight line a poor guide; the narrow-passage search uses it).
    obstacle_heuristic: bool = False
    # Joins: false = rotate at the join pose, drive straight, rotate (exact for a unicycle);
    # true = one segment interpolating position and heading (the narrow-passage search's: a
    # centimetre of offset is no reason to stop and turn in a door).
    direct_join: bool = False
    # A direct join must be drivable: its sideways offset across the mean of its two headings at
    # most this fraction of its length along it (a chair cannot step sideways). A sideways step
    # stalled office_gap_03; 0.25 was measured slower (paper_corridor seed 3: 65 s, was 31 s).
    direct_join_lateral_ratio: float = 0.5
    clearance_m: float = 0.05  # covering circles, as the MPC measures; = its safety margin
    # Near the goal the requirement relaxes linearly, min(clearance_m, floor + slope * distance),
    # with floor = min(goal_min_clearance_m, the goal pose's own clearance): a goal the user put
    # in a tight pocket (whose mapped walls are a cell thicker than the real ones) stays
    # reachable, while the rest of the manoeuvre keeps clearance_m.
    goal_min_clearance_m: float = 0.01
    goal_clearance_slope: float = 0.05  # m per m: clearance_m again 1.4 m from the goal
    # Covering circles of the check; 0 = the robot's (= the MPC's), so the controller sees the
    # planned poses as the planner does.
    footprint_circles: int = 0
    join_tolerance_m: float = 0.1  # how close to a path/current pose counts as joined
    join_heading_tolerance_rad: float = 0.1
    # The plain plan's arrival heading is uncertain by this much: the turn-in-place test must
    # pass from each of arrival - tol, arrival, arrival + tol (the short way each).
    arrival_heading_tolerance_rad: float = 0.3
    max_expansions: int = 30000  # search budget; exhausted -> plain A* path (and a note)

    def __post_init__(self) -> None:
        for name in ("search_radius_m", "xy_resolution_m", "primitive_length_m",
                     "preferred_clearance_m",
                     "join_tolerance_m", "join_heading_tolerance_rad"):
            value = getattr(self, name)
            require(math.isfinite(value) and value > 0, name, f"must be > 0, got {value}")
        for name in ("max_curvature", "switch_penalty_m", "rotation_cost_m_per_rad",
                     "arrival_heading_tolerance_rad",
                     "clearance_m", "goal_clearance_slope", "goal_min_clearance_m",
                     "clearance_weight", "turn_clearance_weight", "direct_join_lateral_ratio"):
            value = getattr(self, name)
            require(math.isfinite(value) and value >= 0, name, f"must be >= 0, got {value}")
        require(self.footprint_circles >= 0, "footprint_circles",
                f"must be >= 0 (0 = the robot's), got {self.footprint_circles}")
        require(self.heading_bins >= 8, "heading_bins", f"must be >= 8, got {self.heading_bins}")
        require(self.n_curvatures >= 1 and self.n_curvatures % 2 == 1, "n_curvatures",
                f"must be odd and >= 1 (straight included), got {self.n_curvatures}")
        require(1 <= self.rotation_step_bins < self.heading_bins, "rotation_step_bins",
                f"must be in [1, heading_bins), got {self.rotation_step_bins}")
        require(math.isfinite(self.reverse_penalty) and self.reverse_penalty >= 1,
                "reverse_penalty", f"must be >= 1 (keeps the heuristic admissible), got "
                f"{self.reverse_penalty}")
        require(self.max_expansions >= 1, "max_expansions",
                f"must be >= 1, got {self.max_expansions}")
        require(self.primitive_length_m <= self.search_radius_m, "primitive_length_m",
                f"must be <= search_radius_m ({self.search_radius_m}), got "
                f"{self.primitive_length_m}")


@dataclass
class PassageConfig:
    """Narrow passages on the route (jaxwheel.planning.passages).

    Passability: a passage whose free width across (measured along the 2-D path from the
    distance to the costmap's lethal cells) is below the footprint's width + 2 ``min_margin_m``
    is closed and A* is rerun, at most ``max_reroutes`` times; a route that still needs such a
    passage (or none without it) raises :class:`jaxwheel.planning.passages.PassageTooNarrowError`,
    whose message names the passage, its width and the width needed. Path points within the
    circumscribed radius of the start or goal are not judged (the chair stands at the start; the
    goal's own clearance is the final approach's matter).

    Footprint-aware search: where a pose of the smoothed A* path (tangent heading) is within the
    circumscribed radius + ``narrow_clearance_m`` of an obstacle and its exact rectangle keeps
    less than ``narrow_clearance_m``, the stretch from ``window_before_m`` before the first such
    pose to ``window_after_m`` after the last is replaced by a Hybrid-A* manoeuvre on the exact
    rectangle keeping ``min_margin_m`` (the approach's primitives, lattice and costs, with this
    section's ``preferred_clearance_m``, ``clearance_weight``, ``turn_clearance_weight``,
    ``rotation_cost_m_per_rad`` and ``max_expansions``, the 2-D obstacle-aware heuristic and
    direct joins), searched
    in a square ``search_margin_m`` beyond the window's poses.

    ``min_margin_m`` should equal the controller's minimum (creep-speed) margin.
    """

    enabled: bool = True
    min_margin_m: float = 0.03
    max_reroutes: int = 3
    width_probe_m: float = 2.0  # farthest the free width across is measured (m)
    narrow_clearance_m: float = 0.10
    window_before_m: float = 2.0
    window_after_m: float = 1.0
    search_margin_m: float = 1.0
    preferred_clearance_m: float = 0.10  # covering-circle clearance below which poses cost more
    clearance_weight: float = 2.0
    turn_clearance_weight: float = 10.0  # turning in the tight part costs more: align first
    rotation_cost_m_per_rad: float = 1.5  # in-place turns (the approach's 0.5): only if needed
    max_expansions: int = 40000

    def __post_init__(self) -> None:
        for name in ("min_margin_m", "narrow_clearance_m", "window_before_m", "window_after_m",
                     "search_margin_m", "clearance_weight", "turn_clearance_weight",
                     "rotation_cost_m_per_rad"):
            value = getattr(self, name)
            require(math.isfinite(value) and value >= 0, name, f"must be >= 0, got {value}")
        for name in ("width_probe_m", "preferred_clearance_m"):
            value = getattr(self, name)
            require(math.isfinite(value) and value > 0, name, f"must be > 0, got {value}")
        require(self.max_reroutes >= 0, "max_reroutes", f"must be >= 0, got {self.max_reroutes}")
        require(self.max_expansions >= 1, "max_expansions",
                f"must be >= 1, got {self.max_expansions}")


@dataclass
class PlannerConfig:
    """A* on a Nav2 costmap and the path handed to the MPC.

    Traversal cost of a cell with Nav2 cost c <= 252: ``1 + cost_weight * c / 252`` (the form of
    Nav2 Smac 2D's ``cost_travel_multiplier``, whose default is 2.0); inscribed (253) and lethal
    (254) cells are impassable; unknown (255) cells are free when ``allow_unknown`` (Nav2's
    default) and impassable otherwise. ``costmap`` is the inflation used to build the costmap
    the planner is given. ``approach`` is the heading-aware final approach (ApproachConfig),
    ``passages`` the passability verdict and the footprint-aware search through narrow passages
    (PassageConfig).

    A start or goal on an impassable cell: ``start_goal_policy = "error"`` raises NoPathError
    naming the pose; ``"nearest_free"`` moves it to the nearest passable cell centre within
    ``nearest_free_radius_m`` (Nav2's planners use a 0.5 m goal tolerance likewise).
    """

    heuristic: str = DEFAULT_HEURISTIC
    cost_weight: float = 2.0
    allow_unknown: bool = True
    start_goal_policy: str = "nearest_free"
    nearest_free_radius_m: float = 0.5
    spacing_m: float = 0.05  # resampled pose spacing; one cell of Nav2's 0.05 m maps
    smoothing: PathSmoothingConfig = field(default_factory=PathSmoothingConfig)
    costmap: CostmapConfig = field(default_factory=CostmapConfig)
    approach: ApproachConfig = field(default_factory=ApproachConfig)
    passages: PassageConfig = field(default_factory=PassageConfig)

    def __post_init__(self) -> None:
        require(self.heuristic in HEURISTICS, "heuristic",
                f"must be one of {list(HEURISTICS)}, got {self.heuristic!r}")
        require(math.isfinite(self.cost_weight) and self.cost_weight >= 0, "cost_weight",
                f"must be finite and >= 0, got {self.cost_weight}")
        require(self.start_goal_policy in START_GOAL_POLICIES, "start_goal_policy",
                f"must be one of {list(START_GOAL_POLICIES)}, got {self.start_goal_policy!r}")
        require(math.isfinite(self.nearest_free_radius_m) and self.nearest_free_radius_m >= 0,
                "nearest_free_radius_m", f"must be >= 0 m, got {self.nearest_free_radius_m}")
        require(math.isfinite(self.spacing_m) and self.spacing_m > 0, "spacing_m",
                f"must be > 0 m, got {self.spacing_m}")


CONFIG_SCHEMAS = {"planner": PlannerConfig}
