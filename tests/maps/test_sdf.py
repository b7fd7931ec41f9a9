"""Signed distance field: exact against brute force, sign, bilinear gradient vs finite differences."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxwheel.maps.grid import OccupancyGrid
from jaxwheel.maps.sdf import sdf_query, signed_distance_field


@pytest.fixture(scope="module")
def grid():
    rng = np.random.default_rng(0)
    data = np.where(rng.random((23, 31)) < 0.08, 100, 0).astype(np.int8)
    data[10:14, 12:18] = 100
    return OccupancyGrid(data, 0.1, (-1.0, 0.5, 0.0))


def brute_sdf(occ, res):
    cells = np.argwhere(np.ones_like(occ))
    obs, free = np.argwhere(occ), np.argwhere(~occ)
    out = np.zeros(occ.shape)
    for r, c in cells:
        if occ[r, c]:
            out[r, c] = -(np.sqrt(((free - (r, c)) ** 2).sum(1)).min() * res - 0.5 * res)
        else:
            out[r, c] = np.sqrt(((obs - (r, c)) ** 2).sum(1)).min() * res - 0.5 * res
    return out


def test_sdf_is_exact_and_signed(grid):
    sdf = signed_distance_field(grid)
    occ = grid.data >= 50
    ref = brute_sdf(occ, grid.resolution)
    np.testing.assert_allclose(np.asarray(sdf.values), ref, atol=1e-6)
    assert np.all(np.asarray(sdf.values)[occ] < 0) and np.all(np.asarray(sdf.values)[~occ] > 0)


def test_query_at_cell_centres_returns_the_values(grid):
    sdf = signed_distance_field(grid)
    rc = np.argwhere(np.ones(grid.shape, bool))
    pts = grid.cell_to_world(rc)
    got = np.asarray(jax.jit(sdf_query)(sdf, jnp.asarray(pts, jnp.float32)))
    np.testing.assert_allclose(got, np.asarray(sdf.values)[rc[:, 0], rc[:, 1]], atol=1e-5)


def test_query_broadcasts_leading_axes(grid):
    sdf = signed_distance_field(grid)
    pts = jnp.asarray(np.random.default_rng(1).uniform(0, 2, (4, 5, 2)) + [-0.5, 0.7],
                      jnp.float32)
    out = jax.jit(sdf_query)(sdf, pts)
    assert out.shape == (4, 5)
    np.testing.assert_allclose(np.asarray(out).ravel(),
                               np.asarray(sdf_query(sdf, pts.reshape(-1, 2))), atol=1e-6)


def test_gradient_matches_finite_differences(grid):
    rng = np.random.default_rng(2)
    with jax.enable_x64(True):
        sdf64 = signed_distance_field(grid, dtype=np.float64)
        pts = rng.uniform([-0.8, 0.7], [1.8, 2.5], (40, 2))
        query = jax.jit(sdf_query)
        grad = jax.jit(jax.vmap(jax.grad(sdf_query, argnums=1), (None, 0)))(
            sdf64, jnp.asarray(pts))
        eps = 1e-6
        for axis in range(2):
            step = np.zeros(2)
            step[axis] = eps
            fd = (np.asarray(query(sdf64, jnp.asarray(pts + step)))
                  - np.asarray(query(sdf64, jnp.asarray(pts - step)))) / (2 * eps)
            np.testing.assert_allclose(np.asarray(grad)[:, axis], fd, atol=1e-5)


def test_sdf_of_a_rotated_grid_follows_the_origin():
    data = np.zeros((20, 20), np.int8)
    data[10, 10] = 100
    yaw = 0.6
    grid = OccupancyGrid(data, 0.1, (1.0, 2.0, yaw))
    sdf = signed_distance_field(grid)
    centre = grid.cell_to_world(np.array([10, 10]))
    away = centre + 0.5 * np.array([np.cos(yaw), np.sin(yaw)])  # 5 cells along the grid's +x
    assert float(sdf_query(sdf, jnp.asarray(centre, jnp.float32))) == pytest.approx(-0.05, abs=1e-5)
    assert float(sdf_query(sdf, jnp.asarray(away, jnp.float32))) == pytest.approx(0.45, abs=1e-5)


def test_empty_grid_is_far_everywhere():
    sdf = signed_distance_field(OccupancyGrid(np.zeros((5, 6), np.int8), 0.1))
    assert np.all(np.asarray(sdf.values) > 1.0)
