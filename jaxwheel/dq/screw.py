"""Screw motion: log/exp of unit dual quaternions, the screw power D^tau and ScLERP.

``log(D)`` is half the SE(3) twist, ``[(theta/2) l, (d/2) l + (theta/2) m]`` (6 numbers: real
then dual vector part) for the screw (angle theta, displacement d, axis direction l, moment m).
It is computed with dual numbers: write D = (w + eps w_d) + (v + eps v_d); the half angle is
phi = atan2(|v|, w) and log D = (phi/|v|)^ (v + eps v_d) in dual arithmetic, i.e.

    real  = f v,     dual = f v_d - g w_d v,     f = phi/|v|,  g = (1 - f w)/|v|^2

(using w w_d + v.v_d = 0 for unit D). ``exp`` inverts it the same way:

    exp(a + eps b) = [cos phi, sinc(phi) a] + eps [-(a.b) sinc(phi), sinc(phi) b + (a.b) h a],
    phi = |a|,  h = (cos phi - sinc phi)/phi^2.

f, g, sinc and h use series expansions for small angles behind guarded ``jnp.where`` (both
branches finite), so values *and gradients* are finite at the identity and for pure
translations. ``log`` takes the representative with w >= 0 (angle in [0, pi]), so
log(D) = log(-D) and ``power`` follows the shorter screw, like pytransform3d.
"""

import jax.numpy as jnp

from jaxwheel.dq._quat import canonical_sign, exp_factors, log_factors
from jaxwheel.dq.core import conj, mul


def log(d):
    """Logarithm of unit dual quaternions (..., 8) -> (..., 6) = [real vec, dual vec].

    Singular only at a rotation angle of exactly pi (axis sign ambiguous; either value is valid).
    """
    d = d * canonical_sign(d)
    w, v = d[..., 0], d[..., 1:4]
    w_d, v_d = d[..., 4], d[..., 5:8]
    f, g = log_factors(w, jnp.sum(v * v, axis=-1))
    log_real = f[..., None] * v
    log_dual = f[..., None] * v_d - (g * w_d)[..., None] * v
    return jnp.concatenate([log_real, log_dual], axis=-1)


def exp(xi):
    """Exponential of (..., 6) = [a, b] (half twists, as returned by ``log``) -> unit DQ (..., 8)."""
    a, b = xi[..., :3], xi[..., 3:]
    cos_phi, sinc, h = exp_factors(jnp.sum(a * a, axis=-1))
    a_dot_b = jnp.sum(a * b, axis=-1)
    q_r = jnp.concatenate([cos_phi[..., None], sinc[..., None] * a], axis=-1)
    q_d = jnp.concatenate(
        [(-a_dot_b * sinc)[..., None], sinc[..., None] * b + (a_dot_b * h)[..., None] * a],
        axis=-1,
    )
    return jnp.concatenate([q_r, q_d], axis=-1)


def _tau_column(tau, like):
    """tau as an array of d's dtype with a trailing axis, to broadcast against (..., 6)."""
    return jnp.asarray(tau, dtype=like.dtype)[..., None]


def power(d, tau):
    """Screw power D^tau = exp(tau log D): angle and displacement scaled by tau, same axis.

    tau broadcasts against the leading axes of d: d (8,) with tau (3,) gives (3, 8);
    d (N, 8) with tau (N,) gives (N, 8); d (N, 8) with tau (K, 1) gives (K, N, 8).
    """
    xi = log(d)
    return exp(_tau_column(tau, xi) * xi)


def relative_shortest(d0, d1):
    """D0^-1 D1 (unit inputs), negated where its real scalar part is < 0 (shortest screw)."""
    rel = mul(conj(d0), d1)
    return rel * canonical_sign(rel)


def sclerp(d0, d1, tau):
    """Screw linear interpolation D0 (D0^-1 D1)^tau along the shortest screw.

    tau = 0 gives d0 and tau = 1 gives d1 (up to sign). For planar poses the path is the
    constant-twist (constant v, w) arc. tau broadcasts against the common leading axes of d0 and
    d1 as in ``power`` (one call yields many via poses).
    """
    return mul(d0, power(relative_shortest(d0, d1), tau))
