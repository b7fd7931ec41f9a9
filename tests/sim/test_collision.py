"""Exact rectangle-vs-cell collision and clearance against a brute-force sampled reference."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from jaxwheel.maps.grid import OccupancyGrid
from jaxwheel.robot import WheelchairParams
from jaxwheel.sim.collision import CollisionChecker, chassis_rectangle, disc_clearance

RES = 0.05
ROBOT = WheelchairParams()


def make_grid(seed=0):
    rng = np.random.default_rng(seed)
    data = np.zeros((80, 80), np.int8)
    data[rng.random(data.shape) < 0.02] = 100
    data[40:44, 10:30] = 100
    return OccupancyGrid(data, RES, (-1.0, -1.0, 0.0))


GRID = make_grid()


@pytest.fixture(scope="module")
def checker():
    return CollisionChecker(GRID, ROBOT, window_m=1.0)


def brute_force(pose, step=0.004):
    """Sample the rectangle's interior and boundary; exact point-to-square distances."""
    rect = chassis_rectangle(ROBOT)
    xs = np.arange(rect.x_min, rect.x_max + 1e-9, step)
    ys = np.arange(-rect.half_width, rect.half_width + 1e-9, step)
    gx, gy = np.meshgrid(xs, ys)
    c, s = np.cos(pose[2]), np.sin(pose[2])
    wx = pose[0] + c * gx - s * gy
    wy = pose[1] + s * gx + c * gy
    rc = GRID.world_to_cell(np.stack([wx, wy], -1))
    occ = GRID.occupied_mask()
    inside = GRID.geometry.in_bounds(rc)
    hit = np.zeros(rc.shape[:-1], bool)
    hit[inside] = occ[rc[inside][:, 0], rc[inside][:, 1]]
    hit |= ~inside
    boundary = np.zeros_like(gx, bool)
    boundary[0, :] = boundary[-1, :] = boundary[:, 0] = boundary[:, -1] = True
    bx, by = wx[boundary], wy[boundary]
    cells = np.argwhere(occ)
    centres = GRID.cell_to_world(cells)
    d = np.maximum(np.abs(np.stack([bx, by], -1)[:, None, :] - centres[None]) - RES / 2, 0)
    dist = np.sqrt((d ** 2).sum(-1)).min()
    return bool(hit.any()), float(dist)


@given(
    x=st.floats(0.3, 2.3), y=st.floats(0.3, 2.3), th=st.floats(-np.pi, np.pi),
)
def test_matches_brute_force(checker, x, y, th):
    pose = np.array([x, y, th])
    collides, clearance = checker.check(pose)
    ref_hit, ref_dist = brute_force(pose)
    if ref_hit:
        assert collides
    elif ref_dist > 0.01:
        assert not collides
        assert clearance == pytest.approx(min(ref_dist, 1.0), abs=0.004)


def test_touching_distance_along_a_wall():
    data = np.zeros((100, 100), np.int8)
    data[:, 60] = 100  # wall x in [3.0, 3.05]
    ck = CollisionChecker(OccupancyGrid(data, RES, (0.0, 0.0, 0.0)), ROBOT, 1.0)
    for gap in (0.5, 0.1, 0.01):
        collides, clearance = ck.check([3.0 - ROBOT.footprint_x_max - gap, 2.5, 0.0])
        assert not collides and clearance == pytest.approx(gap, abs=1e-5)
    assert ck.check([3.0 - ROBOT.footprint_x_max + 0.01, 2.5, 0.0])[0]
    # Rotated by 90 deg the chair's side faces the wall: half width away.
    collides, clearance = ck.check([3.0 - ROBOT.footprint_half_width - 0.2, 2.5, np.pi / 2])
    assert not collides and clearance == pytest.approx(0.2, abs=1e-5)


def test_off_the_map_is_a_collision():
    ck = CollisionChecker(OccupancyGrid(np.zeros((40, 40), np.int8), RES), ROBOT, 1.0)
    assert not ck.check([1.0, 1.0, 0.0])[0]
    assert ck.check([1.7, 1.0, 0.0])[0]  # nose (x + 0.735) beyond the 2 m map


def test_disc_clearance():
    rect = chassis_rectangle(ROBOT)
    d = disc_clearance(np.array([0.0, 0.0, 0.0]), rect,
                       np.array([[1.735, 0.0], [0.0, 0.777], [0.2, 0.0]]), np.array([0.5, 0.25, 0.3]))
    np.testing.assert_allclose(d[:2], [0.5, 0.25], atol=1e-9)
    assert d[2] < 0


@pytest.mark.parametrize("origin", [(-1.0, -1.0, 0.0), (0.3, -0.2, 0.4)])
def test_host_check_equals_the_jax_window_test(origin):
    """``check`` (numba, float64) against ``check_batch`` (JAX footprint_clearance, float32) on
    poses all over a map with a rotated origin too, off the map included."""
    rng = np.random.default_rng(4)
    data = np.zeros((120, 120), np.int8)
    data[rng.random(data.shape) < 0.002] = 100
    data[50:54, 20:70] = 100
    grid = OccupancyGrid(data, RES, origin)
    ck = CollisionChecker(grid, ROBOT, window_m=0.6)
    local = np.stack([rng.uniform(-0.3, 6.3, 1500), rng.uniform(-0.3, 6.3, 1500)], -1)
    c, s = np.cos(origin[2]), np.sin(origin[2])
    xy = np.asarray(origin[:2]) + local @ np.array([[c, s], [-s, c]])
    poses = np.concatenate([xy, rng.uniform(-4, 4, (1500, 1))], -1)
    ref_hit, ref_clear = ck.check_batch(poses)
    got = np.array([ck.check(p) for p in poses])
    assert 0.1 < ref_hit.mean() < 0.9
    np.testing.assert_array_equal(got[:, 0].astype(bool), ref_hit)
    np.testing.assert_allclose(got[:, 1], ref_clear, atol=2e-5)
    with pytest.raises(ValueError, match="finite"):
        ck.check([np.nan, 0.0, 0.0])
