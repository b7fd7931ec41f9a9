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
    """

    shortcut: bool = True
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
        require(self.iterations >= 0, "iterations", f"must be >= 0, got {self.iterations}")
        require(0 <= self.weight_data <= 1, "weight_data",
                f"must be in [0, 1], got {self.weight_data}")
        # Jacobi-style updates stay stable for weight_smooth <= 0.5.
        require(0 <= self.weight_smooth <= 0.5, "weight_smooth",
                f"must be in [0, 0.5], got {self.weight_smooth}")
        require(0 < self.check_step_cells <= 1, "check_step_cells",
                f"must be in (0, 1], got {self.check_step_cells}")


@dataclass
class PlannerConfig:
    """A* on a Nav2 costmap and the path handed to the MPC.

    Traversal cost of a cell with Nav2 cost c <= 252: ``1 + cost_weight * c / 252`` (the form of
    Nav2 Smac 2D's ``cost_travel_multiplier``, whose default is 2.0); inscribed (253) and lethal
    (254) cells are impassable; unknown (255) cells are free when ``allow_unknown`` (Nav2's
    default) and impassable otherwise. ``costmap`` is the inflation used to build the costmap
    the planner is given.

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
