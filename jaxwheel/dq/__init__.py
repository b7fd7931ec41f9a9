"""Unit dual quaternions in JAX: 8-vectors ``[q_r (w,x,y,z), q_d (w,x,y,z)]``, q_d = 0.5 t q_r.

Module-level pure functions that broadcast over leading axes and are safe under jit, vmap and
grad (finite gradients at the identity, pure translations and pure rotations).
"""

from jaxwheel.dq.core import (
    conj,
    from_quat_translation,
    identity,
    inverse,
    mul,
    normalize,
    rotation,
    transform_point,
    translation,
)
from jaxwheel.dq.interpolation import decoupled_interp, paper_appendix_interp
from jaxwheel.dq.planar import from_pose, to_pose, wrap_angle
from jaxwheel.dq.screw import exp, log, power, sclerp

__all__ = [
    "conj",
    "decoupled_interp",
    "exp",
    "from_pose",
    "from_quat_translation",
    "identity",
    "inverse",
    "log",
    "mul",
    "normalize",
    "paper_appendix_interp",
    "power",
    "rotation",
    "sclerp",
    "to_pose",
    "transform_point",
    "translation",
    "wrap_angle",
]
