"""Config schema of ``controller=ipopt_mpc`` (jaxwheel.control.ipopt_controller): the MPC
controller's schema plus an ``ipopt`` section. Kept apart from the controller (which needs
CasADi, the ``ipopt`` extra) so that every app can compose and check the config."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

from jaxwheel.control.config import ControllerConfig, sections_from_dicts
from jaxwheel.errors import require

IPOPT_BACKENDS = ("native", "callback")
COLD_STARTS = ("follow", "zeros")
SHOOTINGS = ("single", "multiple")
TIME_CLOCKS = ("cpu", "wall")


@dataclass
class IpoptControlConfig:
    """How ``ipopt_mpc`` solves each cycle's NLP (the paper's controller: Ipopt every cycle).

    ``backend``: native (the NLP as CasADi expressions, jaxwheel.control.ipopt_native) or
    callback (the JAX cost through Python callbacks, jaxwheel.control.ipopt; slower, for
    comparison). A solve that Ipopt does not report solved (``Solve_Succeeded`` /
    ``Solved_To_Acceptable_Level``) or that took longer than ``time_limit_s`` fails the cycle:
    the Supervisor brakes, recovers or stops the chair as after an unsafe MPC solution."""

    SECTION: ClassVar[str] = "ipopt"

    backend: str = "native"
    # s per solve, one control period of the simulator (10 Hz): a solve that took longer is
    # late (failed), on the clock ``time_clock``: cpu = the solving thread's CPU time (what the
    # solve costs; on a shared, loaded host the wall time mostly measures the other processes),
    # wall = elapsed time, also Ipopt's own max_wall_time (it stops there). On a dedicated core
    # (the chair) the two agree.
    time_limit_s: float = 0.1
    time_clock: str = "cpu"
    tol: float = 1e-6  # Ipopt tol; the JAX solve is float32 (cost ~1e-6 relative)
    acceptable_tol: float = 1e-1  # see jaxwheel.control.ipopt.IpoptSettings (SDF cell kinks)
    acceptable_iter: int = 5
    max_iter: int = 200
    warm_mu_init: float = 1e-4  # barrier parameter of warm-started solves
    # The first guess without a warm start (first cycle, after a brake or a failed solve):
    # follow = the controls that move along the reference (in the bounds), zeros = stand still
    cold_start: str = "follow"
    # native only: single (controls are the variables) | multiple (states too); see docs/ipopt.md
    shooting: str = "multiple"
    # native only: the largest SDF grid (cells) the NLP takes; a larger map is a ConfigError
    # when the controller first sees it (its values are parameters copied at every solve)
    max_grid_cells: int = 1_000_000

    def __post_init__(self) -> None:
        require(self.backend in IPOPT_BACKENDS, "ipopt.backend",
                f"must be one of {list(IPOPT_BACKENDS)}, got {self.backend!r}")
        require(self.cold_start in COLD_STARTS, "ipopt.cold_start",
                f"must be one of {list(COLD_STARTS)}, got {self.cold_start!r}")
        for name in ("time_limit_s", "tol", "acceptable_tol", "warm_mu_init"):
            value = getattr(self, name)
            require(isinstance(value, int | float) and math.isfinite(value) and value > 0,
                    f"ipopt.{name}", f"must be a finite number > 0, got {value!r}")
        require(self.time_clock in TIME_CLOCKS, "ipopt.time_clock",
                f"must be one of {list(TIME_CLOCKS)}, got {self.time_clock!r}")
        require(self.shooting in SHOOTINGS, "ipopt.shooting",
                f"must be one of {list(SHOOTINGS)}, got {self.shooting!r}")
        for name in ("acceptable_iter", "max_iter", "max_grid_cells"):
            require(getattr(self, name) >= 1, f"ipopt.{name}",
                    f"must be >= 1, got {getattr(self, name)}")


@dataclass
class IpoptMPCConfig(ControllerConfig):
    """``controller=ipopt_mpc``: the MPC's reference, via points, cost (``controller/cost``),
    safety layer and recovery, with Ipopt solving the NLP instead of the gradient solver (the
    ``solver`` section is unused)."""

    name: str = "ipopt_mpc"
    ipopt: IpoptControlConfig = field(default_factory=IpoptControlConfig)

    def __post_init__(self) -> None:
        sections_from_dicts(self)
        super().__post_init__()


CONFIG_SCHEMAS = {"controller/ipopt_mpc": IpoptMPCConfig}
