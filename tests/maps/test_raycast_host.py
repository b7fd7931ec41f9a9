"""The simulator's numba ray caster against the independent DDA reference and the JAX caster."""

import math

import numpy as np
import pytest

from jaxwheel.maps.lidar import prepare_raycast, raycast_prepared
from jaxwheel.maps.raycast_host import HostRaycaster
from tests.maps.test_lidar import (
    ANGLES,
    RANGE_MAX,
    RANGE_MIN,
    RES,
    random_world,
    reference_ranges,
)


@pytest.mark.parametrize("seed", range(8))
def test_host_raycast_matches_dda_reference_and_jax(seed):
    rng = np.random.default_rng(100 + seed)
    occ = random_world(rng, density=[0.0, 0.01, 0.05, 0.15][seed % 4])
    if seed == 4:
        occ[:] = False  # nothing to hit at all
    caster = HostRaycaster(occ, RES)
    rmap = prepare_raycast(occ, RES)
    free = np.argwhere(~occ)
    for _ in range(3):
        r, c = free[rng.integers(len(free))]
        pose = np.array([(c + rng.random()) * RES, (r + rng.random()) * RES, rng.uniform(-3, 3)])
        got = caster.cast((0.0, 0.0, 0.0), pose, ANGLES, RANGE_MIN, RANGE_MAX)
        assert got.dtype == np.float32 and got.shape == ANGLES.shape
        ref = reference_ranges(occ, (0.0, 0.0), pose, ANGLES, RANGE_MIN, RANGE_MAX)
        np.testing.assert_allclose(got, ref, atol=2e-5)
        jax_ranges = np.asarray(raycast_prepared(rmap, (0.0, 0.0, 0.0), pose.astype(np.float32),
                                                 ANGLES.astype(np.float32), RANGE_MIN, RANGE_MAX))
        np.testing.assert_allclose(got, jax_ranges, atol=2e-4)


def test_grazing_beams_long_corridors_origin_yaw_and_inside_obstacle():
    occ = np.zeros((64, 80), bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    occ[20, 10:70] = True
    occ[40, 40] = True
    caster = HostRaycaster(occ, RES)
    grazing = np.concatenate([ANGLES, [1e-4, -1e-4, math.pi / 2 + 1e-4, math.pi, 0.0]])
    for pose in [(2.345, 3.21, 0.0), (0.15, 2.05, 0.0), (4.0, 2.15, 0.0), (7.85, 6.25, 0.4)]:
        got = caster.cast((0.0, 0.0, 0.0), pose, grazing, 0.0, 50.0)
        ref = reference_ranges(occ, (0.0, 0.0), pose, grazing, 0.0, 50.0)
        np.testing.assert_allclose(got, ref, atol=2e-5)
    # A rotated, shifted origin: the same rays in the grid frame.
    ox, oy, yaw = 1.5, -2.0, 0.7
    c, s = math.cos(yaw), math.sin(yaw)
    x, y, th = 3.03, 2.71, 0.3
    world = (ox + c * x - s * y, oy + s * x + c * y, th + yaw)
    got = caster.cast((ox, oy, yaw), world, ANGLES, 0.1, 5.0)
    np.testing.assert_allclose(got, reference_ranges(occ, (0.0, 0.0), (x, y, th), ANGLES, 0.1,
                                                     5.0), atol=2e-5)
    inside = caster.cast((0.0, 0.0, 0.0), (4.05, 4.05, 0.0), ANGLES, 0.1, 5.0)
    assert np.all(inside == np.float32(0.1))  # the sensor sits in an obstacle cell
