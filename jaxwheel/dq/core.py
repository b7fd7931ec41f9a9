"""Dual-quaternion algebra: product, conjugate, inverse, normalisation, rigid transforms.

A dual quaternion is an array with a trailing axis of 8, ``[q_r (w,x,y,z), q_d (w,x,y,z)]``,
representing ``q_r + eps q_d``. A *unit* dual quaternion (|q_r| = 1, q_r . q_d = 0) encodes the
rigid transform "rotate by q_r, then translate by t" with ``q_d = 0.5 t q_r`` (t as the pure
quaternion [0, t]); ``mul(a, b)`` composes like ``T_a T_b``. D and -D are the same transform.
All functions broadcast over leading axes and are pure jnp code (jit/vmap/grad safe).
"""

import jax.numpy as jnp

from jaxwheel.dq._quat import pure, qconj, qmul, qrotate


def real(d):
    """Real (rotation) part q_r, shape (..., 4)."""
    return d[..., :4]


def dual(d):
    """Dual part q_d, shape (..., 4)."""
    return d[..., 4:]


def _join(q_r, q_d):
    q_r, q_d = jnp.broadcast_arrays(q_r, q_d)
    return jnp.concatenate([q_r, q_d], axis=-1)


def identity(dtype=jnp.float32):
    """The identity transform [1, 0, 0, 0, 0, 0, 0, 0]."""
    return jnp.zeros(8, dtype=dtype).at[0].set(1.0)


def mul(a, b):
    """Dual-quaternion product a b = a_r b_r + eps (a_r b_d + a_d b_r); composes like T_a T_b."""
    a_r, a_d = real(a), dual(a)
    b_r, b_d = real(b), dual(b)
    return _join(qmul(a_r, b_r), qmul(a_r, b_d) + qmul(a_d, b_r))


def conj(d):
    """Quaternion conjugate of both parts, q_r* + eps q_d*. For unit d this is the inverse."""
    return _join(qconj(real(d)), qconj(dual(d)))


def inverse(d):
    """Multiplicative inverse (q_r^-1) + eps (-q_r^-1 q_d q_r^-1); needs q_r != 0.

    Also correct for non-unit dual quaternions; for unit ones it equals ``conj(d)``.
    """
    q_r, q_d = real(d), dual(d)
    r_inv = qconj(q_r) / jnp.sum(q_r * q_r, axis=-1, keepdims=True)
    return _join(r_inv, -qmul(qmul(r_inv, q_d), r_inv))


def normalize(d):
    """Nearest unit dual quaternion: q_r / |q_r| + eps (q_d / |q_r| - (q_r.q_d) q_r / |q_r|^3).

    Removes the component of q_d along q_r, so the result satisfies both unit conditions.
    Needs q_r != 0.
    """
    q_r, q_d = real(d), dual(d)
    norm2 = jnp.sum(q_r * q_r, axis=-1, keepdims=True)
    norm = jnp.sqrt(norm2)
    r_dot_d = jnp.sum(q_r * q_d, axis=-1, keepdims=True)
    return _join(q_r / norm, q_d / norm - (r_dot_d / (norm2 * norm)) * q_r)


def from_quat_translation(q, t):
    """Unit dual quaternion of rotation q (..., 4) [w,x,y,z] followed by translation t (..., 3)."""
    q = jnp.asarray(q)
    t = jnp.asarray(t, dtype=q.dtype)
    return _join(q, 0.5 * qmul(pure(t), q))


def rotation(d):
    """Rotation quaternion q_r of d, shape (..., 4)."""
    return real(d)


def translation(d):
    """Translation t = vec(2 q_d q_r*) of a unit dual quaternion d, shape (..., 3)."""
    return 2.0 * qmul(dual(d), qconj(real(d)))[..., 1:]


def transform_point(d, p):
    """Apply the rigid transform d to points p (..., 3): R p + t."""
    return qrotate(real(d), p) + translation(d)
