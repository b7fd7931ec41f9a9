"""Shared strategies and numpy reference helpers for the jaxwheel.dq tests."""

import numpy as np
import pytransform3d.transformations as pt
from hypothesis import strategies as st

# XLA on CPU flushes subnormals to zero, so keep them out of the inputs.
coord = st.floats(-5.0, 5.0, allow_subnormal=False)
angle = st.floats(-np.pi, np.pi, allow_subnormal=False)
unit_interval = st.floats(0.0, 1.0, allow_subnormal=False)


@st.composite
def planar_poses(draw):
    return np.array([draw(coord), draw(coord), draw(angle)])


@st.composite
def unit_quaternions(draw):
    q = np.array([draw(st.floats(-1.0, 1.0, allow_subnormal=False)) for _ in range(4)])
    norm = np.linalg.norm(q)
    if norm < 1e-2:
        q, norm = np.array([1.0, 0.0, 0.0, 0.0]), 1.0
    return q / norm


@st.composite
def spatial_dqs(draw):
    """Random 3-D unit dual quaternions (numpy float64), built with pytransform3d."""
    q = draw(unit_quaternions())
    t = np.array([draw(coord) for _ in range(3)])
    return pt.dual_quaternion_from_pq(np.r_[t, q])


def random_spatial_dqs(rng, n):
    """n random 3-D unit dual quaternions (numpy float64, shape (n, 8)) via pytransform3d."""
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    t = rng.uniform(-3.0, 3.0, size=(n, 3))
    return np.stack(
        [pt.dual_quaternion_from_pq(np.r_[ti, qi]) for ti, qi in zip(t, q, strict=False)]
    )


def same_transform(d_a, d_b, atol):
    """Whether two (batches of) dual quaternions are equal up to the sign ambiguity D ~ -D."""
    d_a, d_b = np.asarray(d_a, dtype=float), np.asarray(d_b, dtype=float)
    err_plus = np.max(np.abs(d_a - d_b), axis=-1)
    err_minus = np.max(np.abs(d_a + d_b), axis=-1)
    return bool(np.all(np.minimum(err_plus, err_minus) <= atol))


def angle_diff(a, b):
    """Smallest signed difference a - b of angles."""
    return (np.asarray(a) - np.asarray(b) + np.pi) % (2.0 * np.pi) - np.pi
