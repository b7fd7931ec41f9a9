"""Ray casting against an independent per-beam DDA and a box room; noise (3-D clouds:
tests/sim/test_sensing3d.py)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxwheel.maps.config import LidarConfig
from jaxwheel.maps.lidar import (
    beam_angles,
    lidar_pose,
    prepare_raycast,
    raycast,
    raycast_prepared,
    simulate_scan,
)

SHAPE = (64, 80)
RES = 0.1
N_BEAMS = 180
ANGLES = np.linspace(-math.pi, math.pi, N_BEAMS, endpoint=False) + 0.0123
RANGE_MIN, RANGE_MAX = 0.05, 6.0


def dda_reference(occ, p_cells, phi, t_max):
    """Amanatides-Woo traversal in float64, one beam at a time: distance (cells) to the first
    occupied cell, or None. Cells outside the grid are free."""
    h, w = occ.shape
    x, y = p_cells
    dx, dy = math.cos(phi), math.sin(phi)
    col, row = math.floor(x), math.floor(y)
    if 0 <= row < h and 0 <= col < w and occ[row, col]:
        return 0.0
    step_c = 1 if dx > 0 else -1
    step_r = 1 if dy > 0 else -1
    t_dx = abs(1.0 / dx) if dx != 0 else math.inf
    t_dy = abs(1.0 / dy) if dy != 0 else math.inf
    next_x = ((col + 1 - x) if dx > 0 else (x - col)) * t_dx if dx != 0 else math.inf
    next_y = ((row + 1 - y) if dy > 0 else (y - row)) * t_dy if dy != 0 else math.inf
    while True:
        if next_x < next_y:
            t, col, next_x = next_x, col + step_c, next_x + t_dx
        else:
            t, row, next_y = next_y, row + step_r, next_y + t_dy
        if t > t_max:
            return None
        if 0 <= row < h and 0 <= col < w and occ[row, col]:
            return t


def reference_ranges(occ, origin, pose, angles, range_min, range_max, res=RES):
    ox, oy = origin
    p = ((pose[0] - ox) / res, (pose[1] - oy) / res)
    out = []
    for a in angles:
        t = dda_reference(occ, p, pose[2] + a, range_max / res)
        r = range_max if t is None else min(max(t * res, range_min), range_max)
        out.append(r)
    return np.array(out)


def random_world(rng, density):
    occ = rng.random(SHAPE) < density
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    return occ


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("block", [8, 1, 4])
def test_raycast_matches_dda_reference(seed, block):
    rng = np.random.default_rng(seed)
    occ = random_world(rng, density=[0.0, 0.01, 0.05, 0.15][seed % 4])
    free = np.argwhere(~occ)
    r, c = free[rng.integers(len(free))]
    pose = np.array([(c + rng.random()) * RES, (r + rng.random()) * RES, rng.uniform(-3, 3)])
    origin = (0.0, 0.0)
    got = np.asarray(
        raycast(jnp.asarray(occ), (0.0, 0.0, 0.0), RES, jnp.asarray(pose, jnp.float32),
                jnp.asarray(ANGLES, jnp.float32), RANGE_MIN, RANGE_MAX,
                block=block)
    )
    ref = reference_ranges(occ, origin, pose, ANGLES, RANGE_MIN, RANGE_MAX)
    np.testing.assert_allclose(got, ref, atol=2e-4)


def test_box_room_ranges_are_analytic():
    # Walls are the outer ring of cells; the free interior spans [RES, W*RES - RES] in x.
    occ = np.zeros(SHAPE, bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    h, w = SHAPE
    x0, x1, y0, y1 = RES, (w - 1) * RES, RES, (h - 1) * RES
    sx, sy, th = 2.345, 3.21, 0.4
    got = np.asarray(raycast(occ, (0.0, 0.0, 0.0), RES, (sx, sy, th), ANGLES, 0.0, 50.0))
    phi = th + ANGLES
    c, s = np.cos(phi), np.sin(phi)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (x1 - sx) / c, (x0 - sx) / c)
        ty = np.where(s > 0, (y1 - sy) / s, (y0 - sy) / s)
    np.testing.assert_allclose(got, np.minimum(tx, ty), atol=1e-4)


def test_origin_offset_and_yaw_equal_grid_frame_cast():
    rng = np.random.default_rng(7)
    occ = random_world(rng, 0.03)
    pose_grid = np.array([3.03, 2.71, 0.3])
    expect = np.asarray(raycast(occ, (0.0, 0.0, 0.0), RES, pose_grid, ANGLES, 0.0, 5.0))
    ox, oy, yaw = 1.5, -2.0, 0.7
    c, s = math.cos(yaw), math.sin(yaw)
    world = (ox + c * pose_grid[0] - s * pose_grid[1], oy + s * pose_grid[0] + c * pose_grid[1],
             pose_grid[2] + yaw)
    got = np.asarray(raycast(occ, (ox, oy, yaw), RES, world, ANGLES, 0.0, 5.0))
    np.testing.assert_allclose(got, expect, atol=2e-4)


def test_no_hit_reports_range_max_and_inside_obstacle_range_min():
    occ = np.zeros(SHAPE, bool)
    got = np.asarray(raycast(occ, (0.0, 0.0, 0.0), RES, (3.0, 3.0, 0.0), ANGLES, 0.1, 2.0))
    assert np.all(got == np.float32(2.0))
    occ[30, 30] = True
    got = np.asarray(raycast(occ, (0.0, 0.0, 0.0), RES, (3.05, 3.05, 0.0), ANGLES, 0.1, 2.0))
    assert np.all(got == np.float32(0.1))


def test_lidar_pose_composes_se2():
    robot = np.array([[1.0, 2.0, 0.5], [-3.0, 0.5, -2.9]])
    mount = (0.6, 0.2, 0.3)

    def mat(x, y, t):
        return np.array([[math.cos(t), -math.sin(t), x], [math.sin(t), math.cos(t), y], [0, 0, 1]])

    got = np.asarray(lidar_pose(robot, mount))
    for pose, g in zip(robot, got, strict=True):
        m = mat(*pose) @ mat(*mount)
        np.testing.assert_allclose(g[:2], m[:2, 2], atol=1e-6)
        assert math.isclose(math.cos(g[2]), m[0, 0], abs_tol=1e-6)
        assert math.isclose(math.sin(g[2]), m[1, 0], abs_tol=1e-6)
        assert -math.pi < g[2] <= math.pi


def test_simulate_scan_noise_uses_the_key():
    cfg = LidarConfig(noise_std=0.02, range_max=4.0)
    occ = np.zeros(SHAPE, bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    occ[:, 40:] = False  # an opening: beams through it hit nothing within range
    pose = (2.0, 3.2, 0.0)
    angles, exact = simulate_scan(None, occ, (0.0, 0.0, 0.0), RES, pose,
                                  LidarConfig(noise_std=0.0, range_max=4.0))
    assert angles.shape == (cfg.n_beams,)
    np.testing.assert_allclose(np.diff(np.asarray(angles)), math.radians(0.5), atol=1e-6)
    _, a = simulate_scan(jax.random.PRNGKey(1), occ, (0.0, 0.0, 0.0), RES, pose, cfg)
    _, b = simulate_scan(jax.random.PRNGKey(1), occ, (0.0, 0.0, 0.0), RES, pose, cfg)
    _, c = simulate_scan(jax.random.PRNGKey(2), occ, (0.0, 0.0, 0.0), RES, pose, cfg)
    a, b, c, exact = map(np.asarray, (a, b, c, exact))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    no_return = exact >= cfg.range_max
    assert no_return.any() and (~no_return).sum() > 200
    assert np.all(a[no_return] == np.float32(cfg.range_max))
    err = (a - exact)[~no_return & (exact < cfg.range_max - 0.1)]
    assert 0.015 < err.std() < 0.025 and abs(err.mean()) < 0.005


def test_beam_angles_cover_the_field_of_view():
    full = np.asarray(beam_angles(LidarConfig()))
    assert full.shape == (720,) and math.isclose(full[0], -math.pi, abs_tol=1e-6)
    assert math.isclose(full[-1], math.pi - math.radians(0.5), abs_tol=1e-5)
    part = np.asarray(beam_angles(LidarConfig(n_beams=181, fov_deg=90, angle_min_deg=-45)))
    assert math.isclose(part[-1], math.pi / 4, abs_tol=1e-6)


@pytest.fixture(scope="module")
def random_worlds():
    """Random worlds (incl. an empty one and one with a free border) with random sensor poses."""
    worlds = []
    for seed in range(8):
        rng = np.random.default_rng(100 + seed)
        occ = random_world(rng, density=[0.0, 0.01, 0.05, 0.15, 0.3][seed % 5])
        if seed == 5:
            occ[:, :3] = occ[:, -3:] = False  # beams leave the grid through its sides
        if seed == 6:
            occ[:] = False  # nothing to hit: the distance field has no obstacle
        free = np.argwhere(~occ)
        poses = []
        for _ in range(3):
            r, c = free[rng.integers(len(free))]
            poses.append(np.array([(c + rng.random()) * RES, (r + rng.random()) * RES,
                                   rng.uniform(-3, 3)], np.float32))
        worlds.append((occ, poses))
    return worlds


@pytest.mark.parametrize("n_sphere", [0, 12, 40])
def test_prepared_raycast_equals_exact_raycast_on_random_worlds(random_worlds, n_sphere):
    # Same crossing arithmetic: the prepared path must reproduce the exact caster, whatever
    # the sphere-tracing budget (0 = plain windowed walk from the sensor).
    angles = jnp.asarray(ANGLES, jnp.float32)
    for occ, poses in random_worlds:
        rmap = prepare_raycast(occ, RES)
        for pose in poses:
            want = np.asarray(raycast(occ, (0.0, 0.0, 0.0), RES, pose, angles, RANGE_MIN,
                                      RANGE_MAX))
            got = np.asarray(raycast_prepared(rmap, (0.0, 0.0, 0.0), pose, angles, RANGE_MIN,
                                              RANGE_MAX, n_sphere=n_sphere, n_tail=16))
            np.testing.assert_allclose(got, want, atol=1e-5)
            ref = reference_ranges(occ, (0.0, 0.0), pose, ANGLES, RANGE_MIN, RANGE_MAX)
            np.testing.assert_allclose(got, ref, atol=2e-4)


def test_prepared_raycast_grazing_beams_and_box_room():
    # Beams almost parallel to the walls of a box room graze them for many cells (slow for
    # sphere tracing); with a tiny tail batch the loop must still resolve every one exactly.
    occ = np.zeros(SHAPE, bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    occ[20, 10:70] = True
    rmap = prepare_raycast(occ, RES)
    grazing = np.concatenate([ANGLES, np.array([1e-4, -1e-4, math.pi / 2 + 1e-4, math.pi])])
    grazing = grazing.astype(np.float32)  # the reference sees the angles the caster sees
    angles = jnp.asarray(grazing)
    for pose in [(2.345, 3.21, 0.0), (0.15, 2.05, 0.0), (4.0, 2.15, 0.0), (7.85, 6.25, 0.4)]:
        pose = np.asarray(pose, np.float32)
        want = np.asarray(raycast(occ, (0.0, 0.0, 0.0), RES, pose, angles, 0.0, 50.0))
        got = np.asarray(raycast_prepared(rmap, (0.0, 0.0, 0.0), pose, angles, 0.0, 50.0,
                                          n_tail=2))
        np.testing.assert_allclose(got, want, atol=1e-5)
        ref = reference_ranges(occ, (0.0, 0.0), pose, grazing, 0.0, 50.0)
        np.testing.assert_allclose(got, ref, atol=2e-4)


def test_prepared_raycast_origin_yaw_and_inside_obstacle():
    rng = np.random.default_rng(11)
    occ = random_world(rng, 0.03)
    occ[30, 30] = True
    rmap = prepare_raycast(occ, RES)
    ox, oy, yaw = 1.5, -2.0, 0.7
    c, s = math.cos(yaw), math.sin(yaw)
    for pose_grid in ([3.03, 2.71, 0.3], [3.05, 3.05, 0.0]):
        x, y, th = pose_grid
        world = (ox + c * x - s * y, oy + s * x + c * y, th + yaw)
        want = np.asarray(raycast(occ, (ox, oy, yaw), RES, world, ANGLES, 0.1, 5.0))
        got = np.asarray(raycast_prepared(rmap, (ox, oy, yaw), world, ANGLES, 0.1, 5.0))
        np.testing.assert_allclose(got, want, atol=1e-5)
    assert np.all(got == np.float32(0.1))  # the last pose lies inside the obstacle cell


def test_prepare_raycast_distance_field_is_exact_at_vertices():
    # Brute force: distance from each vertex to the nearest occupied square.
    rng = np.random.default_rng(5)
    occ = rng.random((9, 7)) < 0.1
    occ[4, 3] = True
    vd = np.asarray(prepare_raycast(occ, RES).vertex_dist)
    cells = np.argwhere(occ)
    for vr in range(occ.shape[0] + 1):
        for vc in range(occ.shape[1] + 1):
            dx = np.maximum(np.maximum(cells[:, 1] - vc, vc - cells[:, 1] - 1), 0)
            dy = np.maximum(np.maximum(cells[:, 0] - vr, vr - cells[:, 0] - 1), 0)
            assert math.isclose(vd[vr, vc], np.hypot(dx, dy).min(), abs_tol=1e-6)
    with pytest.raises(ValueError, match="2-D"):
        prepare_raycast(np.zeros(5, bool), RES)
