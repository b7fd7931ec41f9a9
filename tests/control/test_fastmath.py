"""The vectorised float32 sin/cos against numpy's float64 ones."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxwheel.control.fastmath import sin_cos

_sin_cos = jax.jit(sin_cos)


def test_accurate_over_a_wide_range_and_at_the_quadrant_edges():
    quadrants = np.arange(-40, 41) * (np.pi / 4)  # every octant boundary of [-10 pi, 10 pi]
    x = np.concatenate([np.linspace(-1e4, 1e4, 400_001), np.linspace(-7, 7, 100_001), quadrants,
                        np.nextafter(quadrants, np.inf), [0.0, -0.0]]).astype(np.float32)
    s, c = _sin_cos(jnp.asarray(x))
    x64 = x.astype(np.float64)
    assert np.max(np.abs(np.asarray(s, np.float64) - np.sin(x64))) < 2e-7
    assert np.max(np.abs(np.asarray(c, np.float64) - np.cos(x64))) < 2e-7


@settings(deadline=None, max_examples=30)
@given(st.floats(-300.0, 300.0, width=32))
def test_derivatives_are_cos_and_minus_sin(x):
    ds = jax.grad(lambda t: sin_cos(t)[0])(jnp.float32(x))
    dc = jax.grad(lambda t: sin_cos(t)[1])(jnp.float32(x))
    assert abs(float(ds) - np.cos(np.float64(np.float32(x)))) < 1e-6
    assert abs(float(dc) + np.sin(np.float64(np.float32(x)))) < 1e-6


def test_float64_is_exact():
    with jax.enable_x64(True):
        x = jnp.linspace(-50.0, 50.0, 1001, dtype=jnp.float64)
        s, c = sin_cos(x)
        np.testing.assert_array_equal(np.asarray(s), np.sin(np.asarray(x)))
        np.testing.assert_array_equal(np.asarray(c), np.cos(np.asarray(x)))
