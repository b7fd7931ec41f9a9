"""The robot: parameters (config group ``robot``), unicycle kinematics and footprint geometry."""

from jaxwheel.robot.footprint import (
    circumscribed_radius,
    footprint_circles,
    footprint_corners,
    footprint_polygon_world,
    inscribed_radius,
)
from jaxwheel.robot.kinematics import (
    rollout,
    unicycle_dynamics,
    unicycle_step,
    unicycle_step_rk4,
    wrap_angle,
)
from jaxwheel.robot.params import WheelchairParams

__all__ = [
    "WheelchairParams",
    "circumscribed_radius",
    "footprint_circles",
    "footprint_corners",
    "footprint_polygon_world",
    "inscribed_radius",
    "rollout",
    "unicycle_dynamics",
    "unicycle_step",
    "unicycle_step_rk4",
    "wrap_angle",
]
