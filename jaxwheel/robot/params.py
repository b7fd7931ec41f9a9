"""Physical parameters of the robot: footprint, input and acceleration limits, wheels, LiDAR mount.

Hydra schema of the config group ``robot`` (``configs/robot/whill_c2.yaml``, ``jackal.yaml``).
Lengths in metres, angles in radians, the body frame is base_link: origin at the rotation centre
(middle of the rear axle for the WHILL), x forward, y left (REP-103).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from jaxwheel.errors import require


# Not frozen: Hydra merges YAML into the structured node, which a frozen dataclass makes
# read-only. Treat instances as immutable (use dataclasses.replace); they hash by value so they
# can be static arguments of jitted functions.
@dataclass(unsafe_hash=True)
class WheelchairParams:
    """A differential-drive robot described as a unicycle with a rectangular footprint.

    Defaults are the WHILL Model CR/CR2 of the paper (shared/docs/reference.md section 3).
    """

    name: str = "whill_c2"
    # Footprint rectangle about the rotation centre: 0.985 m x 0.554 m (paper); the split of the
    # length about the rear axle is an assumption (reference.md section 3).
    footprint_x_min: float = -0.25
    footprint_x_max: float = 0.735
    footprint_half_width: float = 0.277
    # Added on every side of the rectangle (safety margin); 0 = the bare chassis.
    footprint_padding: float = 0.0
    height: float = 0.945
    # Input limits of the paper: v in [-0.2, 0.4] m/s, w in [-0.2, 0.2] rad/s.
    v_min: float = -0.2
    v_max: float = 0.4
    w_min: float = -0.2
    w_max: float = 0.2
    # Acceleration limits. No figure in the paper; a comfortable value for a seated user
    # (0.5 m/s^2 ~ 0.05 g reaches v_max in 0.8 s; 1.0 rad/s^2 reaches w_max in 0.2 s).
    a_max: float = 0.5
    alpha_max: float = 1.0
    # Serial WHILL models (Model CR / CR2): WHILL/ros_whill WHILL.h.
    wheel_radius: float = 0.1325
    tread: float = 0.496
    # LiDAR mount pose in base_link. The paper says "left front" only; these numbers are an
    # assumption (near the front-left corner, above the armrest).
    lidar_x: float = 0.6
    lidar_y: float = 0.2
    lidar_z: float = 0.8
    lidar_yaw: float = 0.0
    # Circles along x covering the padded rectangle (smooth obstacle costs). With 4 circles the
    # WHILL's covering radius is 0.303 m, 2.6 cm beyond the half width.
    n_footprint_circles: int = 4

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "name":
                require(
                    isinstance(value, str) and value != "", "name", "must be a non-empty string"
                )
                continue
            if f.name == "n_footprint_circles":
                require(
                    isinstance(value, int) and not isinstance(value, bool) and value >= 1,
                    f.name,
                    f"must be an integer >= 1, got {value!r}",
                )
                continue
            require(
                isinstance(value, int | float) and not isinstance(value, bool),
                f.name,
                f"must be a number, got {value!r}",
            )
            require(math.isfinite(value), f.name, f"must be finite, got {value}")
        require(
            self.footprint_x_min < self.footprint_x_max,
            "footprint_x_min",
            f"must be < footprint_x_max, got {self.footprint_x_min} >= {self.footprint_x_max}",
        )
        require(
            self.footprint_half_width > 0,
            "footprint_half_width",
            f"must be > 0, got {self.footprint_half_width}",
        )
        require(
            self.footprint_padding >= 0,
            "footprint_padding",
            f"must be >= 0, got {self.footprint_padding}",
        )
        require(self.height > 0, "height", f"must be > 0, got {self.height}")
        require(
            self.v_min <= self.v_max,
            "v_min",
            f"must be <= v_max, got {self.v_min} > {self.v_max}",
        )
        require(self.v_max > 0, "v_max", f"must be > 0, got {self.v_max}")
        # Standing still must be a feasible command (emergency stop, goal reached).
        require(self.v_min <= 0, "v_min", f"must be <= 0 so the robot can stop, got {self.v_min}")
        require(
            self.w_min <= self.w_max,
            "w_min",
            f"must be <= w_max, got {self.w_min} > {self.w_max}",
        )
        require(self.w_max > 0, "w_max", f"must be > 0, got {self.w_max}")
        require(self.w_min <= 0, "w_min", f"must be <= 0, got {self.w_min}")
        require(self.a_max > 0, "a_max", f"must be > 0, got {self.a_max}")
        require(self.alpha_max > 0, "alpha_max", f"must be > 0, got {self.alpha_max}")
        require(self.wheel_radius > 0, "wheel_radius", f"must be > 0, got {self.wheel_radius}")
        require(self.tread > 0, "tread", f"must be > 0, got {self.tread}")

    @property
    def length(self) -> float:
        """Padded footprint length along x (m)."""
        return self.footprint_x_max - self.footprint_x_min + 2 * self.footprint_padding

    @property
    def width(self) -> float:
        """Padded footprint width along y (m)."""
        return 2 * (self.footprint_half_width + self.footprint_padding)


CONFIG_SCHEMAS = {"robot": WheelchairParams}
