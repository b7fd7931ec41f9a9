"""One MPC problem per control cycle, built in one place.

The controller's compiled step (:func:`jaxwheel.control.controller.controller_step`), the
recorded problems of the benchmarks, the Ipopt cross-check (:mod:`jaxwheel.control.problems`)
and the differentiable closed loop of tuning (:mod:`jaxwheel.control.tuning`) all build their
:class:`~jaxwheel.control.cost.MPCProblem` with :func:`build_problem` (pure JAX, traceable), from
a horizon reference made the way the controller makes it: :func:`cycle_reference` on the host
(tuning has its JAX twin, :func:`jaxwheel.control.tuning.reference_poses`), with the final turn
at the goal latched by :func:`final_turn`.
"""

from __future__ import annotations

import numpy as np

from jaxwheel.control.config import ControllerConfig
from jaxwheel.control.cost import CostWeights, MovingObstacles, MPCProblem, ObstacleField
from jaxwheel.control.mpc import MPCSettings, goal_margins
from jaxwheel.control.reference import PreparedPath, Reference, build_reference
from jaxwheel.control.via_points import via_points


def build_problem(x0, u_prev, reference, goal, field: ObstacleField, lo, hi,
                  moving: MovingObstacles, weights: CostWeights, *, settings: MPCSettings,
                  taus: tuple[float, ...], method: str) -> MPCProblem:
    """The problem of one cycle: via points between ``x0`` (3,) and the horizon's last
    reference pose (``reference`` (N+1, 3)), the local window ``lo``/``hi`` (2,) of the eq. 5
    bounds, and the obstacle/safety margins capped near a tight ``goal`` (3,)
    (:func:`~jaxwheel.control.mpc.goal_margins`). ``settings``, ``taus`` and ``method`` are
    static. ``goal=None``: the settings' static margins (tuning's differentiable closed loop:
    the cap switches on at a distance, a discrete decision like the safety layer's, which its
    rollouts do not model either)."""
    via, via_mask = via_points(x0, reference[-1], taus, method)
    return MPCProblem(
        x0=x0, u_prev=u_prev, reference=reference, via_poses=via, via_mask=via_mask,
        field=field, state_lo=lo, state_hi=hi, moving=moving, weights=weights,
        margins=None if goal is None else goal_margins(x0, goal, field, settings),
    )


def final_turn(turning, dist_goal, tolerance_xy: float, release_distance: float):
    """Whether the reference is the goal pose (turn in place to the goal heading): from within
    ``tolerance_xy`` of the goal until ``max(release_distance, tolerance_xy)`` away again
    (hysteresis against pose noise). Python bools or JAX arrays (tuning's closed loop)."""
    release = max(release_distance, tolerance_xy)
    return (dist_goal <= tolerance_xy) | (turning & (dist_goal <= release))


def cycle_reference(cfg: ControllerConfig, robot, path: np.ndarray | PreparedPath,
                    pose: np.ndarray, goal: np.ndarray, turning: bool = False) -> Reference:
    """The controller's horizon reference along ``path`` (or its :func:`prepare_path`) from
    ``pose``: path headings with ``reference.turn_at_goal`` (else blended into the goal
    heading), the robot's reverse speed and turn rate for manoeuvres; the goal pose at every
    step while ``turning`` (:func:`final_turn`)."""
    r = cfg.reference
    ref = build_reference(
        path, pose, goal, cfg.horizon, cfg.dt, r.nominal_speed, r.goal_decel,
        r.heading_blend_distance, goal_heading=not r.turn_at_goal,
        reverse_speed=-float(robot.v_min), turn_rate=float(robot.w_max),
        curve_turn_rate=r.curve_turn_rate, curve_window_m=r.curve_window_m,
    )
    if turning:
        ref = ref._replace(poses=np.broadcast_to(goal, ref.poses.shape).copy())
    return ref
