"""Pose interpolations other than ScLERP, kept for comparison (the MPC's via-point ablation).

- ``decoupled_interp``: SLERP of the rotation and linear interpolation of the translation; what
  most implementations (and DQ Robotics' ``pow``) actually do. It does not follow the unicycle's
  arc: for (0, 0, 0) -> (1, -1, pi/2) its midpoint is (0.5, -0.5), the screw midpoint is
  (0.293, -0.707).
- ``paper_appendix_interp``: the paper's Appendix A taken literally (it is wrong, see there).

Both broadcast tau like ``jaxwheel.dq.sclerp``.
"""

import jax.numpy as jnp

from jaxwheel.dq._quat import canonical_sign, qconj, qexp, qlog, qmul
from jaxwheel.dq.core import dual, from_quat_translation, mul, real, rotation, translation
from jaxwheel.dq.screw import _tau_column, relative_shortest


def _slerp_quat(q0, q1, tau):
    rel = qmul(qconj(q0), q1)
    rel = rel * canonical_sign(rel)
    half_angle_vec = qlog(rel)
    return qmul(q0, qexp(_tau_column(tau, half_angle_vec) * half_angle_vec))


def decoupled_interp(d0, d1, tau):
    """SLERP of the rotation (shortest way) and linear interpolation of the translation.

    Returns unit dual quaternions with rotation q0 (q0* q1)^tau and translation
    (1 - tau) t0 + tau t1; tau = 0 and 1 give d0 and d1 (up to sign).
    """
    q_tau = _slerp_quat(rotation(d0), rotation(d1), tau)
    t0, t1 = translation(d0), translation(d1)
    t_tau = t0 + _tau_column(tau, t0) * (t1 - t0)
    return from_quat_translation(q_tau, t_tau)


def paper_appendix_interp(d0, d1, tau):
    """The paper's Appendix A, read literally and generalised from tau = 0.5 to any tau.

    Steps of the appendix: D_con = D0* D1 = (s_r + v_r) + eps (s_t + v_t); real part of the
    power: (s_mid + v_mid) = cos(tau theta) + sin(tau theta) v_r/|v_r| (the appendix writes
    0.5 for tau); dual part: (s_t,mid + v_t,mid) = 0.5 (s_t + v_t)(s_mid + v_mid); result
    D0 [(s_mid + v_mid) + eps (s_t,mid + v_t,mid)].

    Reading implemented:
    - theta is "the angle between D0 and D1" read as the 4-D angle between their real
      quaternions, theta = atan2(|v_r|, s_r) = half the relative rotation angle. With that
      reading the real part is the correct quaternion SLERP (the other reading, theta = full
      rotation angle with 0.5 as the half-angle factor, has no tau at all and rotates all the
      way at once). D_con is negated first when s_r < 0 (shortest way, as in ``sclerp``), so
      that only the dual part differs from the correct ScLERP.
    - The dual part is taken literally: 0.5 times the *dual part of D_con* times the powered
      real part; the factor 0.5 is not tau. No normalisation is applied (for planar pose pairs
      the result is still a unit dual quaternion since s_t = 0).

    Why it is wrong: the implied translation is 2 (0.5 q_d,con r_tau) r_tau* = q_d,con, i.e.
    t0 + R0 vec(q_d,con) for *every* tau, where q_d,con = 0.5 t_con q_r,con, so the offset is
    neither 0 nor the relative translation t_con (it is t_con halved and rotated by the relative
    heading, for planar pairs): the position does not move with tau and neither tau = 0 nor
    tau = 1 reproduces D0 or D1 (only the heading interpolates). E.g. (0, 0, 0) -> (1, -1, pi/2)
    gives the position (0, -0.707) for all tau. The correct dual part of
    D_con^tau scales the screw displacement with tau as well (see ``jaxwheel.dq.power``); the
    two other readings of the appendix (q_d -> t, or 0.5 -> tau) jump to the end translation
    at once or reduce to ``decoupled_interp``.
    """
    rel = relative_shortest(d0, d1)
    half_angle_vec = qlog(real(rel))
    r_tau = qexp(_tau_column(tau, half_angle_vec) * half_angle_vec)
    dual_tau = 0.5 * qmul(dual(rel), r_tau)
    r_tau, dual_tau = jnp.broadcast_arrays(r_tau, dual_tau)
    return mul(d0, jnp.concatenate([r_tau, dual_tau], axis=-1))
