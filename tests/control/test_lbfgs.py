"""The compact-form L-BFGS direction against optax.scale_by_lbfgs (the two-loop recursion)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxwheel.control.lbfgs import scale_by_lbfgs_compact


def _directions(transform, grads, params):
    state = transform.init(params[0])
    out = []
    for g, p in zip(grads, params, strict=True):
        d, state = transform.update(g, state, p)
        out.append(d)
    return np.stack(out)


@settings(deadline=None, max_examples=25)
@given(seed=st.integers(0, 10_000), memory=st.sampled_from([1, 2, 3, 10]),
       scale=st.booleans())
def test_same_directions_as_optax_two_loop(seed, memory, scale):
    # An L-BFGS run on a non-convex function with a kink (a negative-curvature pair), a zero
    # step (s = 0: the pair is skipped) and more iterations than memory slots.
    rng = np.random.default_rng(seed)
    n = 9
    a = rng.normal(size=(n, n))
    a = a @ a.T + 0.1 * np.eye(n)
    with jax.enable_x64(True):
        grad = jax.grad(lambda x: 0.5 * x @ a @ x + jnp.sum(jnp.sin(3 * x)))
        x = jnp.asarray(rng.normal(size=n))
        ref = optax.scale_by_lbfgs(memory_size=memory, scale_init_precond=scale)
        state = ref.init(x)
        grads, params = [], []
        for k in range(14):
            g = grad(x) + (2.0 if k == 4 else 0.0)
            grads.append(g)
            params.append(x)
            d, state = ref.update(g, state, x)
            if k != 7:  # k = 7: no step
                x = x - 0.2 * d
        want = _directions(ref, grads, params)
        got = _directions(scale_by_lbfgs_compact(memory, scale), grads, params)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-11 * np.max(np.abs(want)))


def test_batches_with_vmap_and_rejects_empty_memory():
    transform = scale_by_lbfgs_compact(4)
    z = jnp.ones((3, 5))
    state = jax.vmap(transform.init)(z)
    d, state = jax.vmap(transform.update)(z, state, z)
    assert d.shape == (3, 5) and int(state.count[0]) == 1
    # First step: optax's capped reciprocal gradient norm, min(1, 1/|g|) g.
    np.testing.assert_allclose(d, z / np.sqrt(5.0), rtol=1e-6)
    with pytest.raises(ValueError, match="memory_size"):
        scale_by_lbfgs_compact(0)
