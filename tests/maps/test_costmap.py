"""Inflation against a brute-force Nav2 reference; exact EDT against scipy; config checks."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy import ndimage

from jaxwheel.errors import ConfigError
from jaxwheel.maps.config import CostmapConfig
from jaxwheel.maps.costmap import distance_transform, inflate_costmap, signed_distance
from jaxwheel.maps.grid import OccupancyGrid


def nav2_cost(d_cells, resolution, inscribed, inflation_radius, scaling):
    """InflationLayer::computeCost for one cell, with Nav2's cellDistance cut-off."""
    if d_cells > math.ceil(inflation_radius / resolution):
        return 0
    if d_cells == 0:
        return 254
    if d_cells * resolution <= inscribed:
        return 253
    factor = math.exp(-scaling * (d_cells * resolution - inscribed))
    return int(252 * factor)


def brute_costmap(data, resolution, inscribed, cfg):
    """Per cell: min centre-to-centre distance to any obstacle cell, then Nav2's cost."""
    unknown = data < 0
    obstacle = data >= cfg.lethal_threshold
    if cfg.unknown_policy == "lethal":
        obstacle = obstacle | unknown
    obs = np.argwhere(obstacle)
    out = np.zeros(data.shape, np.uint8)
    for (r, c), _ in np.ndenumerate(data):
        d = np.inf if len(obs) == 0 else np.sqrt(((obs - (r, c)) ** 2).sum(1)).min()
        cost = 0 if not np.isfinite(d) else nav2_cost(
            d, resolution, inscribed, cfg.inflation_radius, cfg.cost_scaling_factor)
        if cfg.unknown_policy == "unknown" and unknown[r, c] and cost < 253:
            cost = 255
        out[r, c] = cost
    return out


def random_grid(rng, shape, p_occ, p_unknown):
    u = rng.random(shape)
    data = np.zeros(shape, np.int8)
    data[u < p_occ + p_unknown] = -1
    data[u < p_occ] = 100
    data[(u > 0.97)] = 30  # below the lethal threshold: free
    return data


@pytest.mark.parametrize("policy", ["free", "lethal", "unknown"])
@pytest.mark.parametrize("seed", range(4))
def test_inflation_matches_brute_force_nav2(policy, seed):
    rng = np.random.default_rng(seed)
    shape = (int(rng.integers(5, 30)), int(rng.integers(5, 30)))
    data = random_grid(rng, shape, p_occ=[0.0, 0.01, 0.05, 0.2][seed], p_unknown=0.1)
    res = float(rng.choice([0.05, 0.1, 0.03]))
    cfg = CostmapConfig(
        inflation_radius=float(rng.uniform(0.2, 0.8)),
        cost_scaling_factor=float(rng.uniform(1.0, 12.0)),
        unknown_policy=policy,
    )
    inscribed = float(rng.uniform(0.0, 0.3))
    got = inflate_costmap(OccupancyGrid(data, res, (1.0, -2.0, 0.0)), inscribed, cfg)
    np.testing.assert_array_equal(got.data, brute_costmap(data, res, inscribed, cfg))
    assert got.origin == (1.0, -2.0, 0.0) and got.resolution == res


def test_nav2_values_around_a_single_obstacle():
    data = np.zeros((41, 41), np.int8)
    data[20, 20] = 100
    cfg = CostmapConfig(inflation_radius=0.55, cost_scaling_factor=10.0)
    cm = inflate_costmap(OccupancyGrid(data, 0.05), 0.2, cfg).data
    assert cm[20, 20] == 254
    assert cm[20, 24] == 253  # 0.20 m <= inscribed
    assert cm[20, 25] == int(252 * math.exp(-10 * (0.25 - 0.2)))  # 152, truncated
    row = cm[20, 25:]
    assert np.all(np.diff(row.astype(int)) <= 0)
    # Nav2's cut-off: cells up to ceil(0.55 / 0.05) = 11 cells away are inflated.
    assert cm[20, 20 + 11] == int(252 * math.exp(-10 * (0.55 - 0.2))) > 0
    assert cm[20, 20 + 12] == 0
    assert np.all(cm[0, :] == 0)


def test_unknown_policies():
    data = np.full((10, 10), -1, np.int8)
    data[5, 5] = 100
    data[:, :2] = 0
    grid = OccupancyGrid(data, 0.1)
    free = inflate_costmap(grid, 0.15, CostmapConfig(inflation_radius=0.3, unknown_policy="free"))
    lethal = inflate_costmap(grid, 0.15, CostmapConfig(unknown_policy="lethal"))
    keep = inflate_costmap(grid, 0.15, CostmapConfig(inflation_radius=0.3, unknown_policy="unknown"))
    assert free.data[0, 9] == 0 and free.data[5, 6] == 253
    assert np.all(lethal.data[data < 0] == 254)
    assert keep.data[0, 9] == 255 and keep.data[5, 6] == 253 and keep.data[5, 5] == 254
    assert keep.data[0, 0] == 0  # known free, far from the obstacle


def test_inflation_takes_the_robot_footprint():
    from jaxwheel.robot.footprint import inscribed_radius
    from jaxwheel.robot.params import WheelchairParams

    robot = WheelchairParams()
    data = np.zeros((30, 30), np.int8)
    data[15, 15] = 100
    grid = OccupancyGrid(data, 0.05)
    cfg = CostmapConfig()
    by_params = inflate_costmap(grid, robot, cfg)
    by_radius = inflate_costmap(grid, float(inscribed_radius(robot)), cfg)
    np.testing.assert_array_equal(by_params.data, by_radius.data)
    assert cfg.inflation_radius > inscribed_radius(robot)


@given(st.integers(0, 10_000), st.floats(0.0, 0.4))
def test_distance_transform_equals_scipy(seed, density):
    rng = np.random.default_rng(seed)
    mask = rng.random((int(rng.integers(1, 40)), int(rng.integers(1, 40)))) < density
    got = distance_transform(mask, 0.05)
    if not mask.any():
        assert np.all(np.isinf(got))
    else:
        np.testing.assert_allclose(got, ndimage.distance_transform_edt(~mask) * 0.05, rtol=1e-12)


@given(st.integers(0, 10_000), st.floats(0.01, 0.6))
def test_signed_distance_equals_scipy(seed, density):
    rng = np.random.default_rng(seed)
    mask = rng.random((int(rng.integers(1, 40)), int(rng.integers(1, 40)))) < density
    if not mask.any() or mask.all():
        with pytest.raises(ValueError, match="both obstacle and free"):
            signed_distance(mask, 0.05)
        return
    got = signed_distance(mask, 0.05)
    outside = ndimage.distance_transform_edt(~mask) * 0.05
    inside = ndimage.distance_transform_edt(mask) * 0.05
    ref = np.where(mask, -(inside - 0.025), outside - 0.025).astype(np.float32)
    assert got.dtype == np.float32
    np.testing.assert_array_equal(got, ref)


def test_shared_map_inflation_matches_scipy_reference(shared_maps):
    from jaxwheel.maps.io import load_map

    grid = load_map(shared_maps / "nav2_depot.yaml")
    cfg = CostmapConfig()
    got = inflate_costmap(grid, 0.25, cfg).data
    obstacle = grid.data >= cfg.lethal_threshold
    d = ndimage.distance_transform_edt(~obstacle)
    metres = d * grid.resolution
    ref = np.floor(252 * np.exp(-cfg.cost_scaling_factor * (metres - 0.25)))
    ref = np.where(metres <= 0.25, 253, ref)
    ref = np.where(d > math.ceil(cfg.inflation_radius / grid.resolution), 0, ref)
    ref = np.where(d == 0, 254, ref).astype(np.uint8)
    np.testing.assert_array_equal(got, ref)


@pytest.mark.parametrize(
    "kwargs,field",
    [
        ({"inflation_radius": -0.1}, "inflation_radius"),
        ({"cost_scaling_factor": -1.0}, "cost_scaling_factor"),
        ({"unknown_policy": "maybe"}, "unknown_policy"),
        ({"lethal_threshold": 0}, "lethal_threshold"),
    ],
)
def test_bad_costmap_config_names_the_field(kwargs, field):
    with pytest.raises(ConfigError, match=field):
        CostmapConfig(**kwargs)
