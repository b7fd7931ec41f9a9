"""Log-odds mapping from simulated scans converges to the true map; unseen cells stay unknown."""

import math

import numpy as np
import pytest

from jaxwheel.errors import ConfigError
from jaxwheel.maps.config import LidarConfig, MapperConfig
from jaxwheel.maps.grid import GridGeometry, OccupancyGrid
from jaxwheel.maps.lidar import raycast
from jaxwheel.maps.mapper import (
    OccupancyMapper,
    mapper_init,
    mapper_to_grid,
    mapper_update,
)

RES = 0.1
SHAPE = (60, 70)
ANGLES = np.linspace(-math.pi, math.pi, 360, endpoint=False).astype(np.float32)
LIDAR = LidarConfig(n_beams=360, range_min=0.05, range_max=8.0, noise_std=0.0)


@pytest.fixture(scope="module")
def world():
    """A room (walls 1 cell thick, inner box obstacle) inside a larger unobservable margin."""
    occ = np.zeros(SHAPE, bool)
    occ[5, 5:65] = occ[54, 5:65] = True
    occ[5:55, 5] = occ[5:55, 64] = True
    occ[25:35, 30:40] = True  # a solid box: its interior is never seen
    return occ


def scan(occ, pose):
    return np.asarray(raycast(occ, (0.0, 0.0, 0.0), RES, pose, ANGLES, LIDAR.range_min,
                              LIDAR.range_max))


@pytest.fixture(scope="module")
def mapped(world):
    geometry = GridGeometry(RES, (0.0, 0.0, 0.0), SHAPE)
    mapper = OccupancyMapper(geometry, MapperConfig(), ANGLES, LIDAR)
    poses = [(1.5, 1.5, 0.0), (5.5, 1.5, 1.0), (5.5, 4.5, 2.0), (1.5, 4.5, -1.0),
             (3.5, 1.2, 0.3), (3.5, 4.8, 0.0), (1.2, 3.0, 0.0), (6.0, 3.0, 0.5)]
    for pose in poses:
        mapper.update(scan(world, pose), pose)
    return mapper


def test_mapping_converges_to_the_true_map(world, mapped):
    grid = mapped.grid()
    observed = grid.data >= 0
    truth = np.where(world, 100, 0)
    correct = (grid.data == truth) & observed
    assert observed.sum() > 0.5 * SHAPE[0] * SHAPE[1]
    assert correct.sum() / observed.sum() > 0.95
    # Every wall cell facing the room and the box's faces were seen as occupied.
    assert np.all(grid.data[5, 6:64] == 100) and np.all(grid.data[25, 31:39] == 100)


def test_unobservable_cells_stay_unknown(mapped):
    data = mapped.grid().data
    assert np.all(data[:5, :] == -1) and np.all(data[:, 65:] == -1)  # behind the walls
    assert np.all(data[27:33, 32:38] == -1)  # inside the box


def test_max_range_beams_clear_but_do_not_mark():
    geometry = GridGeometry(RES, (0.0, 0.0, 0.0), SHAPE)
    cfg = MapperConfig()
    ranges = np.full(ANGLES.shape, 2.0, np.float32)  # all "no return" at range_max = 2 m
    state = mapper_init(SHAPE, cfg)
    for _ in range(2):
        state = mapper_update(state, (3.0, 3.0, 0.0), ANGLES, ranges, geometry, cfg,
                              range_min=0.05, range_max=2.0)
    data = mapper_to_grid(state, geometry, cfg).data
    assert not np.any(data == 100)
    rows, cols = np.indices(SHAPE)
    dist = np.hypot((cols + 0.5) * RES - 3.0, (rows + 0.5) * RES - 3.0)
    assert np.all(data[dist < 1.5] == 0)
    assert np.all(data[dist > 2.2] == -1)


def test_one_beam_marks_exactly_its_cells():
    geometry = GridGeometry(1.0, (0.0, 0.0, 0.0), (10, 10))
    cfg = MapperConfig(max_range=100.0)
    state = mapper_init((10, 10), cfg)
    # From (0.5, 0.5) along +x, return at 4.5 m: cells (0,0)..(0,4) free, (0,5) hit.
    state = mapper_update(state, (0.5, 0.5, 0.0), [0.0], [4.5], geometry, cfg,
                          range_max=50.0)
    state = mapper_update(state, (0.5, 0.5, 0.0), [0.0], [4.5], geometry, cfg,
                          range_max=50.0)
    data = mapper_to_grid(state, geometry, cfg).data
    expect = np.full((10, 10), -1, np.int8)
    expect[0, :5] = 0
    expect[0, 5] = 100
    np.testing.assert_array_equal(data, expect)


def test_log_odds_are_clamped():
    geometry = GridGeometry(1.0, (0.0, 0.0, 0.0), (4, 4))
    cfg = MapperConfig(max_range=100.0)
    state = mapper_init((4, 4), cfg)
    for _ in range(30):
        state = mapper_update(state, (0.5, 0.5, 0.0), [0.0], [2.5], geometry, cfg)
    lo = np.asarray(state.log_odds)
    assert math.isclose(lo[0, 3], math.log(0.97 / 0.03), rel_tol=1e-5)  # end at x = 3.0
    assert math.isclose(lo[0, 0], math.log(0.12 / 0.88), rel_tol=1e-5)


def test_mapper_accepts_a_grid_and_checks_shapes():
    grid = OccupancyGrid(np.full((8, 9), -1, np.int8), 0.5, (1.0, 2.0, 0.0))
    mapper = OccupancyMapper(grid, MapperConfig())
    assert mapper.grid().shape == (8, 9) and mapper.grid().origin == (1.0, 2.0, 0.0)
    with pytest.raises(ValueError, match="angles"):
        mapper.update([1.0], (2.0, 3.0, 0.0))
    with pytest.raises(ValueError, match="shape"):
        mapper_update(mapper_init((3, 3)), (0, 0, 0), [0.0], [1.0], grid.geometry)


@pytest.mark.parametrize(
    "kwargs,field",
    [({"prob_hit": 0.4}, "prob_hit"), ({"prob_miss": 0.6}, "prob_miss"),
     ({"free_prob": 0.7}, "free_prob"), ({"max_range": 0.0}, "max_range"),
     ({"clamp_max_prob": 1.0}, "clamp_max_prob")],
)
def test_bad_mapper_config_names_the_field(kwargs, field):
    with pytest.raises(ConfigError, match=field):
        MapperConfig(**kwargs)
