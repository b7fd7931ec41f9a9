"""The closed-loop simulator: chair model, collision, navigation loop, outcomes, suites.

Config group ``sim`` (:class:`SimConfig`); scenarios in ``configs/scenario/``. The main entry
points are :class:`Navigator` (build once, ``run`` many episodes) and :func:`run_episode`.
"""

from jaxwheel.sim.config import (
    ChairConfig,
    DisturbanceZone,
    GoalToleranceConfig,
    PedestrianConfig,
    SimConfig,
)
from jaxwheel.sim.episode import Navigator, run_episode, validate_episode
from jaxwheel.sim.record import (
    OUTCOME_COLLISION,
    OUTCOME_ERROR,
    OUTCOME_REACHED,
    OUTCOME_SAFE_STOP,
    OUTCOME_TIMEOUT,
    OUTCOMES,
    EpisodeRecord,
    EpisodeSummary,
    PlanSnapshot,
    ScanRecord,
)
from jaxwheel.sim.suite import EpisodeSpec, SuiteError, load_suite

__all__ = [
    "OUTCOMES",
    "OUTCOME_COLLISION",
    "OUTCOME_ERROR",
    "OUTCOME_REACHED",
    "OUTCOME_SAFE_STOP",
    "OUTCOME_TIMEOUT",
    "ChairConfig",
    "DisturbanceZone",
    "EpisodeRecord",
    "EpisodeSpec",
    "EpisodeSummary",
    "GoalToleranceConfig",
    "Navigator",
    "PedestrianConfig",
    "PlanSnapshot",
    "ScanRecord",
    "SimConfig",
    "SuiteError",
    "load_suite",
    "run_episode",
    "validate_episode",
]
