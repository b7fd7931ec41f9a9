"""Local control: reference, dual-quaternion via points, the MPC cost and solver, safety, and the
controller registry (config group ``controller``)."""

from jaxwheel.control.config import ControllerConfig, CostWeightsConfig, GoalConfig, RecoveryConfig
from jaxwheel.control.controller import (
    SlerpMPCController,
    available_controllers,
    make_controller,
    register_controller,
)
from jaxwheel.control.cost import (
    CostSettings,
    CostWeights,
    MovingObstacles,
    MPCProblem,
    ObstacleField,
    cost_terms,
    field_distance,
    mpc_cost,
    pack_sdf,
    predict_states,
    total_cost,
)
from jaxwheel.control.interface import ControlInput, ControlOutput, LocalController
from jaxwheel.control.mpc import MPCResult, MPCSettings, MPCState, init_state, solve_mpc
from jaxwheel.control.problem import build_problem
from jaxwheel.control.reference import Reference, build_reference
from jaxwheel.control.via_points import via_points, via_steps

__all__ = [
    "ControlInput",
    "ControlOutput",
    "ControllerConfig",
    "CostSettings",
    "CostWeights",
    "CostWeightsConfig",
    "GoalConfig",
    "LocalController",
    "MPCProblem",
    "MPCResult",
    "MPCSettings",
    "MPCState",
    "MovingObstacles",
    "ObstacleField",
    "RecoveryConfig",
    "Reference",
    "SlerpMPCController",
    "available_controllers",
    "build_problem",
    "build_reference",
    "cost_terms",
    "field_distance",
    "init_state",
    "make_controller",
    "mpc_cost",
    "pack_sdf",
    "predict_states",
    "register_controller",
    "solve_mpc",
    "total_cost",
    "via_points",
    "via_steps",
]

# (registers the baselines and ipopt_mpc)
from jaxwheel.control import baselines, ipopt_controller  # noqa: E402, F401
