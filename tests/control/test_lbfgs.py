"""The compact-form L-BFGS direction against optax.scale_by_lbfgs (the two-loop recursion)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from jaxwheel.control.lbfgs import scale_by_lbfgs_compact


def _directions(transform, grads, params):
    """The directions of an L-BFGS transform fed the given gradients and parameters (one jit)."""

    def run(grads, params):
        def step(state, gp):
            d, state = transform.update(gp[0], state, gp[1])
            return state, d

        return jax.lax.scan(step, transform.init(params[0]), (grads, params))[1]

    return np.asarray(jax.jit(run)(grads, params))


@pytest.mark.parametrize("memory", [1, 3, 10])
@pytest.mark.parametrize("scale", [True, False])
def test_same_directions_as_optax_two_loop(memory, scale):
    # L-BFGS runs on non-convex functions with a kink (a negative-curvature pair), a zero step
    # (s = 0: the pair is skipped) and more iterations than memory slots; optax's own directions
    # drive the iterates, both transforms see the same gradients and parameters.
    with jax.enable_x64(True):
        for seed in range(3):
            rng = np.random.default_rng(seed)
            n = 9
            a = rng.normal(size=(n, n))
            a = a @ a.T + 0.1 * np.eye(n)
            grad = jax.jit(jax.grad(lambda x, a=a: 0.5 * x @ a @ x + jnp.sum(jnp.sin(3 * x))))
            ref = optax.scale_by_lbfgs(memory_size=memory, scale_init_precond=scale)
            update = jax.jit(ref.update)
            x = jnp.asarray(rng.normal(size=n))
            state = ref.init(x)
            grads, params = [], []
            for k in range(14):
                g = grad(x) + (2.0 if k == 4 else 0.0)
                grads.append(g)
                params.append(x)
                d, state = update(g, state, x)
                if k != 7:  # k = 7: no step
                    x = x - 0.2 * d
            grads, params = jnp.stack(grads), jnp.stack(params)
            want = _directions(ref, grads, params)
            got = _directions(scale_by_lbfgs_compact(memory, scale), grads, params)
            np.testing.assert_allclose(got, want, rtol=1e-9,
                                       atol=1e-11 * np.max(np.abs(want)))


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
