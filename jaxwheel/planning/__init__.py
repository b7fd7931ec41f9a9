"""Global planning: optimal 8-connected A* (numba), world-coordinate paths for the MPC and the
heading-aware final approach (Hybrid-A* with reverse and in-place turns)."""

from jaxwheel.planning.approach import Approach, plan_approach
from jaxwheel.planning.astar import (
    DEFAULT_HEURISTIC,
    HEURISTICS,
    NoPathError,
    PlannerInputError,
    astar,
    astar_search,
    prepare_cost,
)
from jaxwheel.planning.config import ApproachConfig, PathSmoothingConfig, PlannerConfig
from jaxwheel.planning.path import Path
from jaxwheel.planning.plan import plan, traversal_costs

__all__ = [
    "Approach",
    "ApproachConfig",
    "DEFAULT_HEURISTIC",
    "HEURISTICS",
    "NoPathError",
    "Path",
    "PathSmoothingConfig",
    "PlannerConfig",
    "PlannerInputError",
    "astar",
    "astar_search",
    "plan",
    "plan_approach",
    "prepare_cost",
    "traversal_costs",
]
