"""Speed-dependent clearance: the margin a careful driver keeps shrinks as they slow down.

One curve, used by the MPC cost (per predicted step, at that step's speed), the safety check
(at the predicted speeds) and by anyone else who needs "how close may the chair come at this
speed" (e.g. a planner's passability verdict: the narrowest passage the chair may use needs the
footprint's width plus twice ``controller.safety.min_margin``):

    margin(speed) = min_margin                                   for speed <= creep_speed
                  = full_margin                                  for speed >= full_speed
                  = linear between the two                       otherwise

``speed`` is the fastest footprint point's speed, |v| + R |w| (R: the footprint's circumscribed
radius, so turning in place near a wall counts as moving). The functions are pure and work on
numpy and JAX arrays alike (inside jit too). The fields live in ``controller.safety``
(``min_margin``, ``creep_speed``, ``full_speed``) and ``controller.cost``
(``min_obstacle_margin``); :func:`check_margins` is their check against the robot.
"""

from __future__ import annotations

import numpy as np

from jaxwheel.errors import require


def _namespace(x):
    import jax

    return jax.numpy if isinstance(x, jax.Array) else np


def speed_margin(speed, full_margin, min_margin, creep_speed: float, full_speed: float):
    """The margin (m) at ``speed`` (m/s, any shape; the sign is ignored): ``min_margin`` up to
    ``creep_speed``, ``full_margin`` from ``full_speed``, linear between (needs
    ``creep_speed < full_speed``). ``min_margin`` above ``full_margin`` is lowered to it (e.g.
    when a tight goal caps the full margin)."""
    xp = _namespace(speed)
    low = xp.minimum(min_margin, full_margin)
    ramp = xp.clip((xp.abs(speed) - creep_speed) / (full_speed - creep_speed), 0.0, 1.0)
    return low + ramp * (full_margin - low)


def footprint_speed(v, w, radius: float):
    """Upper bound (m/s) on the speed of any footprint point under (v, w): |v| + radius |w|."""
    xp = _namespace(v)
    return xp.abs(v) + radius * xp.abs(w)


def check_margins(cost, safety, inscribed: float, where: str = "controller") -> None:
    """ConfigError naming the field when a margin makes every passage impassable: a margin at or
    above the footprint's inscribed radius (``inscribed``, m). The sections' own checks (each
    margin >= 0, each minimum <= its full margin, creep_speed < full_speed) run when they are
    built."""
    for section, name in ((safety, "margin"), (safety, "min_margin"),
                          (cost, "obstacle_margin"), (cost, "min_obstacle_margin")):
        value = getattr(section, name)
        require(value < inscribed, f"{where}.{section.SECTION}.{name}",
                f"must be below the footprint's inscribed radius {inscribed:.3f} m (a margin "
                f"that large leaves no passage the chair could use), got {value}")
