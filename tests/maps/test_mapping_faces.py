"""The mapped faces of obstacles stay where they are under range noise (MapperConfig.hit_offset_m).

The simulator's walls lie on cell boundaries, so a noisy return from a face falls half the time
in the free cell in front of it: without the hit offset that cell is marked (one hit suffices)
and every face grows by a cell, a 0.65 m door maps as 0.55 m. Both backends, seeded noise.
"""

import math

import numpy as np
import pytest

from jaxwheel.errors import ConfigError
from jaxwheel.maps.config import LidarConfig, MapperConfig
from jaxwheel.maps.grid import FREE, OCCUPIED, GridGeometry
from jaxwheel.maps.lidar import beam_angles
from jaxwheel.maps.mapper import mapper_init, mapper_to_grid, mapper_update
from jaxwheel.maps.raycast_host import HostRaycaster
from jaxwheel.maps.scan_insertion import ScanInserter
from jaxwheel.sim.people import occlude_ranges

RES = 0.05
LIDAR = LidarConfig()  # the simulator's: 720 beams, range noise 0.01 m
ANGLES = np.asarray(beam_angles(LIDAR), np.float64)
SHAPE = (70, 90)
GEOM = GridGeometry(RES, (0.0, 0.0, 0.0), SHAPE)
DOOR_ROWS = slice(29, 42)  # 13 free cells: 0.65 m clear
WALL_COLS = slice(45, 48)
CROSS = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], bool)


def _room(door=True):
    occ = np.zeros(SHAPE, bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    if door:
        occ[:, WALL_COLS] = True
        occ[DOOR_ROWS, WALL_COLS] = False
    return occ


def _poses(rng, n, xs, ys):
    """Sensor poses a chair takes near a door: x, y uniform in the ranges, any heading."""
    return [(rng.uniform(*xs), rng.uniform(*ys), rng.uniform(-math.pi, math.pi)) for _ in range(n)]


def _map(occ, poses, cfg, backend, seed=0, discs=None, pose_noise=(0.0, 0.0)):
    """The thresholded grid after one noisy scan per pose (``discs``: per pose, people
    (centres, radii) in front of the walls, or None), each inserted at the pose plus Gaussian
    ``pose_noise`` (xy m, theta rad std: the simulator's localiser)."""
    caster = HostRaycaster(occ, RES)
    rng = np.random.default_rng(seed)
    log_odds = np.zeros(SHAPE, np.float32)
    data = np.full(SHAPE, -1, np.int8)
    inserter = ScanInserter(GEOM, cfg, ANGLES, LIDAR.range_min, LIDAR.range_max)
    state = mapper_init(SHAPE, cfg)
    for k, pose in enumerate(poses):
        exact = caster.cast(GEOM.origin, pose, ANGLES, LIDAR.range_min, LIDAR.range_max)
        if discs is not None and discs[k] is not None:
            exact = occlude_ranges(exact, pose, ANGLES, *discs[k], LIDAR.range_min,
                                   LIDAR.range_max)
        noisy = exact + LIDAR.noise_std * rng.standard_normal(exact.shape)
        noisy = np.where(exact >= LIDAR.range_max, LIDAR.range_max,
                         np.clip(noisy, LIDAR.range_min, LIDAR.range_max)).astype(np.float32)
        pose = np.asarray(pose) + rng.standard_normal(3) * np.array(pose_noise)[[0, 0, 1]]
        if backend == "numba":
            inserter.insert(log_odds, data, pose, noisy)
        else:
            state = mapper_update(state, pose, ANGLES, noisy, GEOM, cfg, LIDAR.range_min,
                                  LIDAR.range_max)
    return data if backend == "numba" else mapper_to_grid(state, GEOM, cfg).data


def _face_cells(occ):
    from scipy.ndimage import binary_dilation

    return binary_dilation(occ, CROSS) & ~occ


def _door_clear_cells(data):
    """Fewest non-occupied cells between the jambs over the wall's columns."""
    rows = np.arange(SHAPE[0])
    widths = []
    for col in range(WALL_COLS.start, WALL_COLS.stop):
        occupied = data[:, col] == OCCUPIED
        below = rows[(rows < DOOR_ROWS.start + 6) & occupied].max()
        above = rows[(rows > DOOR_ROWS.start + 6) & occupied].min()
        widths.append(above - below - 1)
    return min(widths)


@pytest.fixture(scope="module")
def door_poses():
    rng = np.random.default_rng(7)
    near = _poses(rng, 30, (1.0, 2.1), (1.2, 2.3)) + _poses(rng, 10, (2.6, 3.5), (1.2, 2.3))
    return near


@pytest.fixture(scope="module")
def door_maps(door_poses):
    occ = _room()
    return occ, {be: _map(occ, door_poses, MapperConfig(backend=be), be) for be in ("numba", "jax")}


@pytest.mark.parametrize("backend", ["numba", "jax"])
def test_a_door_keeps_its_clear_width_under_range_noise(door_maps, backend):
    occ, maps = door_maps
    data = maps[backend]
    face = _face_cells(occ)
    seen = face & (data != -1)
    assert seen.sum() > 200
    false = (data == OCCUPIED) & ~occ
    assert _door_clear_cells(data) == DOOR_ROWS.stop - DOOR_ROWS.start  # 0.65 m
    assert np.count_nonzero(false & face) <= 0.01 * seen.sum(), np.argwhere(false)
    # Every true face cell the scans saw is occupied (the offset does not thin the walls).
    surface = occ & np.roll(face, 1, 0) | occ & np.roll(face, -1, 0) \
        | occ & np.roll(face, 1, 1) | occ & np.roll(face, -1, 1)
    assert np.all(data[surface & (data != -1)] == OCCUPIED)


@pytest.mark.parametrize("backend", ["numba", "jax"])
def test_a_door_keeps_its_width_with_the_localisers_pose_error(door_poses, backend):
    """Scans fused at the simulator's jittered pose estimate (sim.chair.slam_*_noise)."""
    occ = _room()
    jitter = (0.01, 0.005)
    data = _map(occ, door_poses, MapperConfig(backend=backend), backend, pose_noise=jitter)
    face = _face_cells(occ)
    assert _door_clear_cells(data) == DOOR_ROWS.stop - DOOR_ROWS.start
    assert np.count_nonzero((data == OCCUPIED) & face) <= 0.02 * (face & (data != -1)).sum()
    assert not np.any((data == FREE) & occ)
    # Pushing along the beam instead leaves more: a grazing face is barely entered.
    along = _map(occ, door_poses, MapperConfig(normal_beams=0), "numba", pose_noise=jitter)
    assert np.count_nonzero((along == OCCUPIED) & face) > np.count_nonzero(
        (data == OCCUPIED) & face)


def test_pushes_follow_the_surface_normal():
    from jaxwheel.maps.scan_insertion import push_directions_njit
    from jaxwheel.maps.surface import push_directions

    # A wall y = 2 seen from the origin at 45-80 deg: the push is +y, into the wall.
    angles = np.radians(np.linspace(45.0, 80.0, 36))
    dirs = np.stack([np.cos(angles), np.sin(angles)], -1)
    points = dirs * (2.0 / dirs[:, 1])[:, None]
    is_return = np.ones(len(angles), bool)
    is_return[20] = False  # a gap: its neighbours use the one side that is a return
    push = push_directions(np, points, dirs, is_return, 2, 10.0)
    assert np.allclose(push[is_return], [0.0, 1.0], atol=1e-9)
    # The numba loop and the array version (the JAX mapper's) agree, on noisy points too.
    noisy = points + np.random.default_rng(1).normal(0.0, 0.05, points.shape)
    for gap in (10.0, 0.3):
        assert np.allclose(push_directions_njit(noisy, dirs, is_return, 2, gap),
                           push_directions(np, noisy, dirs, is_return, 2, gap), atol=1e-12)
    # Neighbours beyond the gap (a depth jump) do not count: alone, a return pushes along its beam.
    push = push_directions(np, points, dirs, is_return, 2, 1e-3)
    assert np.allclose(push, dirs)


def test_without_the_offset_the_faces_grow_by_a_cell(door_poses):
    occ = _room()
    data = _map(occ, door_poses, MapperConfig(hit_offset_m=0.0), "numba")
    face = _face_cells(occ)
    seen = face & (data != -1)
    assert np.count_nonzero((data == OCCUPIED) & face) > 0.5 * seen.sum()
    assert _door_clear_cells(data) == DOOR_ROWS.stop - DOOR_ROWS.start - 2  # 0.55 m


def test_backends_agree_with_the_offset(door_maps):
    _, maps = door_maps
    touched = (maps["numba"] != -1) | (maps["jax"] != -1)
    assert np.count_nonzero(maps["numba"] != maps["jax"]) <= max(2, 1e-3 * touched.sum())


@pytest.mark.parametrize("backend", ["numba", "jax"])
def test_thin_obstacles_are_still_mapped(backend):
    occ = _room(door=False)
    occ[20:50, 30] = True  # a one-cell wall
    occ[35, 60] = True  # a one-cell post
    rng = np.random.default_rng(11)
    poses = _poses(rng, 12, (0.4, 1.2), (0.4, 3.0)) + _poses(rng, 12, (1.9, 4.0), (0.4, 3.0))
    data = _map(occ, poses, MapperConfig(backend=backend), backend, seed=3)
    assert np.all(data[20:50, 30] == OCCUPIED)
    assert data[35, 60] == OCCUPIED


@pytest.mark.parametrize("backend", ["numba", "jax"])
def test_a_person_who_leaves_is_cleared(backend):
    occ = _room(door=False)
    person = (np.array([[2.2, 1.75]]), np.array([0.25]))
    rng = np.random.default_rng(5)
    poses = _poses(rng, 16, (0.5, 1.2), (1.2, 2.3))
    data_with = _map(occ, poses[:8], MapperConfig(backend=backend), backend, discs=[person] * 8)
    data = _map(occ, poses, MapperConfig(backend=backend), backend, discs=[person] * 8 + [None] * 8)
    x, y = np.meshgrid((np.arange(SHAPE[1]) + 0.5) * RES, (np.arange(SHAPE[0]) + 0.5) * RES)
    disc = np.hypot(x - 2.2, y - 1.75) <= 0.25 + RES
    assert np.count_nonzero(data_with[disc] == OCCUPIED) >= 8  # the person was mapped
    assert not np.any(data[disc] == OCCUPIED)
    assert np.count_nonzero(data[disc] == FREE) >= 8


def test_bad_push_settings_name_the_field():
    with pytest.raises(ConfigError, match="hit_offset_m"):
        MapperConfig(hit_offset_m=-0.01)
    with pytest.raises(ConfigError, match="normal_beams"):
        MapperConfig(normal_beams=-1)
    with pytest.raises(ConfigError, match="normal_max_gap_m"):
        MapperConfig(normal_max_gap_m=0.0)
    with pytest.raises(ConfigError, match="hit_offset_max_cells"):
        MapperConfig(hit_offset_max_cells=0.5)


def test_the_push_stays_below_half_a_cell_on_fine_maps():
    from jaxwheel.maps.config import hit_offset_cells

    cfg = MapperConfig()
    assert hit_offset_cells(cfg, 0.05) == pytest.approx(0.4)  # 0.02 m
    assert hit_offset_cells(cfg, 0.03) == pytest.approx(0.4)  # 0.012 m, not 0.02 m
    assert hit_offset_cells(cfg, 0.10) == pytest.approx(0.2)  # 0.02 m
