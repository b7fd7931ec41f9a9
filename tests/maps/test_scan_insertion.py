"""The simulator's in-place scan insertion (numba) against the JAX mapper, and its cell rules."""

import math

import numpy as np
import pytest

from jaxwheel.errors import ConfigError
from jaxwheel.maps.config import LidarConfig, MapperConfig
from jaxwheel.maps.grid import GridGeometry
from jaxwheel.maps.lidar import beam_angles, raycast
from jaxwheel.maps.mapper import mapper_init, mapper_to_grid, mapper_update
from jaxwheel.maps.scan_insertion import ScanInserter

LIDAR = LidarConfig(noise_std=0.0)
ANGLES = np.asarray(beam_angles(LIDAR))


def _insert_both(grid, poses, noise, seed=0):
    """The same scans into the JAX mapper's state and into a ScanInserter's arrays."""
    cfg = MapperConfig()
    geom = grid.geometry
    occ = grid.occupied_mask()
    rng = np.random.default_rng(seed)
    state = mapper_init(geom.shape, cfg)
    log_odds = np.asarray(state.log_odds).copy()
    data = np.full(geom.shape, -1, np.int8)
    inserter = ScanInserter(geom, cfg, ANGLES, LIDAR.range_min, LIDAR.range_max)
    for pose in poses:
        ranges = np.asarray(raycast(occ, grid.origin, grid.resolution, pose, ANGLES,
                                    LIDAR.range_min, LIDAR.range_max))
        ranges = (ranges + noise * rng.standard_normal(ranges.shape)).astype(np.float32)
        state = mapper_update(state, pose, ANGLES, ranges, geom, cfg, LIDAR.range_min,
                              LIDAR.range_max)
        inserter.insert(log_odds, data, pose, ranges)
    return state, log_odds, data, cfg


@pytest.mark.parametrize("name", ["turtlebot3_world.yaml", "mpc_maze.yaml"])
def test_agrees_with_the_jax_mapper_on_real_maps(shared_maps, name):
    from jaxwheel.maps.io import load_map

    grid = load_map(shared_maps / name)
    free = np.argwhere(grid.data == 0)
    rng = np.random.default_rng(3)
    poses = []
    for rc in free[rng.choice(len(free), 12, replace=False)]:
        xy = grid.cell_to_world(rc) + rng.uniform(-0.4, 0.4, 2) * grid.resolution
        poses.append((float(xy[0]), float(xy[1]), float(rng.uniform(-math.pi, math.pi))))
    state, log_odds, data, cfg = _insert_both(grid, poses, noise=0.01)
    ref_lo = np.asarray(state.log_odds)
    ref = mapper_to_grid(state, grid.geometry, cfg).data
    touched = (ref != -1) | (data != -1)
    assert touched.sum() > 2000
    # float64 here, float32 in JAX: only beams within rounding of a cell corner may differ.
    assert np.count_nonzero(ref != data) <= max(2, 1e-4 * touched.sum())
    assert np.count_nonzero(ref_lo != log_odds) <= max(2, 1e-4 * touched.sum())
    # The int8 grid is the log-odds thresholded, as mapper_to_grid does.
    from jaxwheel.maps.mapper import MapperState

    np.testing.assert_array_equal(
        mapper_to_grid(MapperState(log_odds), grid.geometry, cfg).data, data)


def test_each_cell_is_updated_once_per_scan_and_hits_win():
    res, shape = 0.1, (40, 40)
    geom = GridGeometry(res, (0.0, 0.0, 0.0), shape)
    cfg = MapperConfig()
    angles = np.linspace(-0.3, 0.3, 61)  # many beams through the cells near the sensor
    inserter = ScanInserter(geom, cfg, angles, 0.05, 8.0)
    log_odds = np.zeros(shape, np.float32)
    data = np.full(shape, -1, np.int8)
    ranges = np.full(angles.shape, 1.5)
    inserter.insert(log_odds, data, (2.0, 2.0, 0.0), ranges)
    logit = lambda p: math.log(p / (1 - p))  # noqa: E731
    values = set(np.unique(log_odds).round(5))
    assert values <= {0.0, round(np.float32(logit(cfg.prob_miss)), 5),
                      round(np.float32(logit(cfg.prob_hit)), 5)}
    assert log_odds[20, 20] == np.float32(logit(cfg.prob_miss))  # the sensor's cell: one miss
    # The end cell of the straight-ahead beam (x = 3.5 m) is a hit even though others pass it.
    assert data[20, 35] == 100 and log_odds[20, 35] == np.float32(logit(cfg.prob_hit))


def test_no_return_beams_clear_but_do_not_mark_and_bad_ranges_are_ignored():
    res, shape = 0.1, (60, 70)
    geom = GridGeometry(res, (0.0, 0.0, 0.0), shape)
    angles = np.linspace(-math.pi, math.pi, 360, endpoint=False)
    inserter = ScanInserter(geom, MapperConfig(), angles, 0.05, 2.0)
    log_odds = np.zeros(shape, np.float32)
    data = np.full(shape, -1, np.int8)
    ranges = np.full(angles.shape, 2.0)
    ranges[:90] = np.nan  # invalid beams neither clear nor mark
    for _ in range(2):
        inserter.insert(log_odds, data, (3.0, 3.0, 0.0), ranges)
    assert not np.any(data == 100)
    rows, cols = np.indices(shape)
    x, y = (cols + 0.5) * res - 3.0, (rows + 0.5) * res - 3.0
    dist, bearing = np.hypot(x, y), np.arctan2(y, x)
    seen = (dist < 1.5) & (bearing > angles[95]) & (bearing < angles[-5])
    assert np.all(data[seen] == 0)
    assert np.all(data[(dist > 0.3) & (bearing < angles[85])] == -1)
    assert np.all(data[dist > 2.2] == -1)


def test_bad_input_is_reported():
    geom = GridGeometry(0.1, (0.0, 0.0, 0.0), (10, 10))
    inserter = ScanInserter(geom, MapperConfig(), np.zeros(4))
    with pytest.raises(ValueError, match="geometry shape"):
        inserter.insert(np.zeros((5, 5), np.float32), np.zeros((5, 5), np.int8), (0, 0, 0),
                        np.ones(4))
    with pytest.raises(ValueError, match="float32"):
        inserter.insert(np.zeros((10, 10)), np.zeros((10, 10), np.int8), (0, 0, 0), np.ones(4))
    with pytest.raises(ValueError, match="3 ranges for 4 beam angles"):
        inserter.insert(np.zeros((10, 10), np.float32), np.zeros((10, 10), np.int8), (0, 0, 0),
                        np.ones(3))
    with pytest.raises(ConfigError, match="backend"):
        MapperConfig(backend="cuda")
