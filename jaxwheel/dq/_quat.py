"""Quaternion helpers for the dual-quaternion module.

Quaternions are arrays with a trailing axis of 4, ``[w, x, y, z]``, Hamilton product. Rotation
"log" vectors are *half-angle* vectors ``(theta/2) * axis`` (the convention of dual-quaternion
logs, see ``jaxwheel.dq.log``).

The singular points of log/exp (angle -> 0) are handled with the double-``jnp.where`` trick: the
ordinary formula is evaluated on a *safe* argument where the series branch is taken, so neither
the value nor the gradient of the unused branch can be NaN/inf.
"""

import jax.numpy as jnp


def small_angle_threshold(dtype) -> float:
    """Squared-angle threshold below which series expansions replace the closed forms.

    eps**(1/3) balances the truncation error of the series (next term ~ angle**6) against the
    cancellation error of the closed forms (~ eps / angle**2), for both float32 and float64.
    """
    return float(jnp.finfo(dtype).eps) ** (1.0 / 3.0)


def qmul(p, q):
    """Hamilton product p q, broadcasting over leading axes."""
    pw, px, py, pz = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    qw, qx, qy, qz = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return jnp.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        axis=-1,
    )


def qconj(q):
    """Quaternion conjugate [w, -x, -y, -z]."""
    return q * jnp.asarray([1.0, -1.0, -1.0, -1.0], dtype=q.dtype)


def pure(v):
    """The pure quaternion [0, v] of a 3-vector v."""
    return jnp.concatenate([jnp.zeros_like(v[..., :1]), v], axis=-1)


def qrotate(q, v):
    """Rotate 3-vectors v by unit quaternions q (q v q*), via the two-cross-product form."""
    w = q[..., :1]
    u = q[..., 1:]
    uv = jnp.cross(u, v)
    return v + 2.0 * (w * uv + jnp.cross(u, uv))


def canonical_sign(q):
    """+1 where the scalar part is >= 0, else -1 (shape (..., 1)): q and -q are one rotation."""
    return jnp.where(q[..., :1] < 0, -1.0, 1.0).astype(q.dtype)


def log_factors(w, s2):
    """Factors of the (dual) quaternion log at scalar part ``w >= 0`` and ``s2 = |v|**2``.

    Returns ``f = phi / s`` and ``g = (1 - f w) / s2`` with ``phi = atan2(s, w)`` (the half
    angle). ``f`` scales the vector part into the half-angle vector; ``g`` is the derivative term
    needed by the dual part of the DQ log. Series (for unit quaternions, s -> 0):
    f = 1 + s2/6 + 3 s2^2/40, g = 1/3 + 2 s2/15 + 8 s2^2/105.
    """
    small = s2 < small_angle_threshold(s2.dtype)
    s2_safe = jnp.where(small, jnp.ones_like(s2), s2)
    s_safe = jnp.sqrt(s2_safe)
    f_big = jnp.arctan2(s_safe, w) / s_safe
    g_big = (1.0 - f_big * w) / s2_safe
    f = jnp.where(small, 1.0 + s2 / 6.0 + 3.0 * s2 * s2 / 40.0, f_big)
    g = jnp.where(small, 1.0 / 3.0 + 2.0 * s2 / 15.0 + 8.0 * s2 * s2 / 105.0, g_big)
    return f, g


def exp_factors(phi2):
    """Factors of the (dual) quaternion exp at squared half angle ``phi2 = |a|**2``.

    Returns ``(cos phi, sinc phi, h)`` with ``sinc phi = sin(phi)/phi`` and
    ``h = (cos phi - sinc phi) / phi**2`` (the derivative term of the dual part).
    """
    small = phi2 < small_angle_threshold(phi2.dtype)
    phi2_safe = jnp.where(small, jnp.ones_like(phi2), phi2)
    phi_safe = jnp.sqrt(phi2_safe)
    cos_big = jnp.cos(phi_safe)
    sinc_big = jnp.sin(phi_safe) / phi_safe
    h_big = (cos_big - sinc_big) / phi2_safe
    cos_phi = jnp.where(small, 1.0 - phi2 / 2.0 + phi2 * phi2 / 24.0, cos_big)
    sinc = jnp.where(small, 1.0 - phi2 / 6.0 + phi2 * phi2 / 120.0, sinc_big)
    h = jnp.where(small, -1.0 / 3.0 + phi2 / 30.0 - phi2 * phi2 / 840.0, h_big)
    return cos_phi, sinc, h


def qlog(q):
    """Half-angle vector (theta/2) * axis of unit quaternions q, shape (..., 3).

    q and -q give the same result (the rotation angle is taken in [0, pi]).
    """
    q = q * canonical_sign(q)
    v = q[..., 1:]
    f, _ = log_factors(q[..., 0], jnp.sum(v * v, axis=-1))
    return f[..., None] * v


def qexp(a):
    """Unit quaternion [cos|a|, sin|a| a/|a|] of half-angle vectors a (..., 3)."""
    cos_phi, sinc, _ = exp_factors(jnp.sum(a * a, axis=-1))
    return jnp.concatenate([cos_phi[..., None], sinc[..., None] * a], axis=-1)
