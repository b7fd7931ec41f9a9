"""Global planning: optimal 8-connected A* (numba) and world-coordinate paths for the MPC."""

from jaxwheel.planning.astar import (
    DEFAULT_HEURISTIC,
    HEURISTICS,
    NoPathError,
    PlannerInputError,
    astar,
    astar_search,
    prepare_cost,
)
from jaxwheel.planning.config import PathSmoothingConfig, PlannerConfig
from jaxwheel.planning.path import Path
from jaxwheel.planning.plan import plan, traversal_costs

__all__ = [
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
    "prepare_cost",
    "traversal_costs",
]
