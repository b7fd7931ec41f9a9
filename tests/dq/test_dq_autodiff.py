"""jit / vmap / grad: finite-difference gradient checks and finite gradients at singular points.

Every function under test is jitted once per dtype (module-level jit, shared by the cases) to
keep compile time, which dominates on a loaded machine, small.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from dq_testing import random_spatial_dqs

from jaxwheel import dq

SPECIAL_POSES = {
    "identity": np.zeros(3),
    "pure_translation": np.array([0.7, -0.4, 0.0]),
    "pure_rotation": np.array([0.0, 0.0, 0.9]),
}
SPECIAL_SPATIAL = {
    "identity": np.eye(1, 8)[0],
    "pure_translation": np.r_[1.0, 0.0, 0.0, 0.0, 0.0, 0.35, -0.2, 0.1],
    "pure_rotation": np.r_[np.cos(0.4), np.sin(0.4) * np.array([0.6, 0.0, 0.8]), np.zeros(4)],
}
W = np.random.default_rng(0).normal(size=64)  # fixed random weights for scalar test losses


def central_difference(value_fn, x, h=1e-6):
    grad = np.zeros_like(x)
    for i in range(x.size):
        step = np.zeros_like(x)
        step[i] = h
        grad[i] = (float(value_fn(x + step)) - float(value_fn(x - step))) / (2.0 * h)
    return grad


def planar_loss(params):
    """Via poses of sclerp / decoupled / appendix between two planar poses; params (7,)."""
    pose0, pose1, tau = params[:3], params[3:6], params[6]
    d0, d1 = dq.from_pose(pose0), dq.from_pose(pose1)
    taus = jnp.stack([0.5 * tau, tau, 1.0 - 0.3 * tau])
    via = jnp.concatenate(
        [
            dq.to_pose(dq.sclerp(d0, d1, taus)),
            dq.to_pose(dq.decoupled_interp(d0, d1, tau))[None],
            dq.to_pose(dq.paper_appendix_interp(d0, d1, tau))[None],
        ]
    )
    return jnp.sum(jnp.sin(via).ravel() * W[:15])  # sin: insensitive to the theta wrap


def spatial_loss(params, base):
    """power and log at d = base exp(xi); params = (xi (6,), tau)."""
    d = dq.mul(base, dq.exp(params[:6]))
    return jnp.sum(dq.power(d, params[6]) * W[:8]) + jnp.sum(dq.log(d) * W[8:14])


planar_value_and_grad = jax.jit(jax.value_and_grad(planar_loss))
spatial_value_and_grad = jax.jit(jax.value_and_grad(spatial_loss))


def check_against_finite_differences(value_and_grad, params, *args):
    params = np.asarray(params, dtype=np.float64)
    _, auto = value_and_grad(jnp.asarray(params), *args)
    numeric = central_difference(lambda p: value_and_grad(jnp.asarray(p), *args)[0], params)
    auto = np.asarray(auto)
    assert np.all(np.isfinite(auto))
    np.testing.assert_allclose(auto, numeric, rtol=1e-6, atol=1e-7)


def test_planar_gradients_match_finite_differences():
    rng = np.random.default_rng(7)
    with jax.enable_x64(True):
        for _ in range(4):
            params = np.r_[rng.uniform(-2.0, 2.0, size=6), rng.uniform(0.1, 0.9)]
            check_against_finite_differences(planar_value_and_grad, params)
        for pose in SPECIAL_POSES.values():  # pose1 = pose0: the identity relative motion
            check_against_finite_differences(planar_value_and_grad, np.r_[pose, pose, 0.4])


@pytest.mark.parametrize("name", ["random", *sorted(SPECIAL_SPATIAL)])
def test_spatial_gradients_match_finite_differences(name):
    """At xi = 0 for the special points: exactly where log/power use their series branches."""
    rng = np.random.default_rng(5)
    with jax.enable_x64(True):
        if name == "random":
            base = jnp.asarray(random_spatial_dqs(rng, 1)[0])
            params = np.r_[rng.uniform(-0.5, 0.5, size=6), 0.7]
        else:
            base = jnp.asarray(SPECIAL_SPATIAL[name])
            params = np.r_[np.zeros(6), 0.4]
        check_against_finite_differences(spatial_value_and_grad, params, base)


@jax.jit
def raw_gradients(d, pose, tau):
    """Gradient of a random-weighted sum of every public output w.r.t. the raw inputs.

    A NaN/inf anywhere in a Jacobian shows up in this weighted sum. The sclerp cases are batched
    into one call: relative motion = identity (d, d) and the planar pairs (pose, pose) and
    (pose/2, pose) (identity / pure translation / pure rotation relative motion).
    """

    def total(d, pose, tau, xi):
        starts = jnp.stack([d, dq.from_pose(pose), dq.from_pose(0.5 * pose)])
        ends = jnp.stack([d, dq.from_pose(pose), dq.from_pose(pose)])
        via = dq.sclerp(starts, ends, tau)
        outputs = [dq.log(d), dq.exp(xi), dq.power(d, tau), via, dq.to_pose(via)]
        flat = jnp.concatenate([o.ravel() for o in outputs])
        return jnp.sum(flat * W[: flat.size])

    # xi = log(d) is zero at the identity and has a zero rotation part at a pure translation.
    return jax.grad(total, argnums=(0, 1, 2, 3))(d, pose, tau, dq.log(d))


@pytest.mark.parametrize("name", sorted(SPECIAL_SPATIAL))
def test_raw_gradients_are_finite_at_special_points(name):
    """float32 (the deployed dtype); float64 is covered by the finite-difference tests above."""
    grads = raw_gradients(
        jnp.asarray(SPECIAL_SPATIAL[name], dtype=jnp.float32),
        jnp.asarray(SPECIAL_POSES[name], dtype=jnp.float32),
        jnp.asarray(0.3, dtype=jnp.float32),
    )
    for leaf in jax.tree_util.tree_leaves(grads):
        assert np.all(np.isfinite(np.asarray(leaf))), f"non-finite gradient at {name}"


@jax.jit
def batched_versus_vmapped(d0, d1, tau):
    return {
        "broadcast": dq.sclerp(d0, d1, tau),
        "vmap": jax.vmap(dq.sclerp)(d0, d1, tau),
        "shared_broadcast": dq.sclerp(d0[0], d1[0], tau),
        "shared_vmap": jax.vmap(dq.sclerp, in_axes=(None, None, 0))(d0[0], d1[0], tau),
        "log_broadcast": dq.log(d0),
        "log_vmap": jax.vmap(dq.log)(d0),
        "per_example_grad": jax.vmap(
            jax.grad(lambda a, b, t: jnp.sum(dq.sclerp(a, b, t) * W[:8]), argnums=2)
        )(d0, d1, tau),
    }


def test_vmap_agrees_with_broadcasting_under_jit():
    rng = np.random.default_rng(11)
    d0 = jnp.asarray(random_spatial_dqs(rng, 6), jnp.float32)
    d1 = jnp.asarray(random_spatial_dqs(rng, 6), jnp.float32)
    tau = jnp.linspace(0.0, 1.0, 6, dtype=jnp.float32)
    out = batched_versus_vmapped(d0, d1, tau)
    np.testing.assert_allclose(out["vmap"], out["broadcast"], atol=1e-6)
    np.testing.assert_allclose(out["shared_vmap"], out["shared_broadcast"], atol=1e-6)
    np.testing.assert_allclose(out["log_vmap"], out["log_broadcast"], atol=1e-6)
    # The per-example tau gradient equals a one-sided finite difference of the jitted values.
    step = 1e-2
    ahead = batched_versus_vmapped(d0, d1, tau + step)["broadcast"]
    finite = np.sum((np.asarray(ahead) - np.asarray(out["broadcast"])) / step * W[:8], axis=-1)
    np.testing.assert_allclose(out["per_example_grad"], finite, atol=0.05 * np.abs(finite).max())
