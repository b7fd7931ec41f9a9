"""Exact footprint clearance (rectangle vs occupied cells), the SDF-sampled boundary, the speed
curve of the margins and the margin checks."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxwheel.control.clearance import footprint_speed, speed_margin
from jaxwheel.control.config import ControllerConfig
from jaxwheel.control.cost import CostSettings, MovingObstacles, footprint_clearance, pack_sdf
from jaxwheel.control.safety import check_predictions, static_clearance
from jaxwheel.errors import ConfigError
from jaxwheel.maps.grid import OccupancyGrid
from jaxwheel.maps.sdf import signed_distance_field
from jaxwheel.robot import WheelchairParams
from jaxwheel.robot.footprint import (
    boundary_spacing,
    footprint_boundary,
    footprint_corners,
    footprint_rectangle,
)

RES = 0.05
ROBOT = WheelchairParams()
SETTINGS = CostSettings.from_config(ControllerConfig(), ROBOT)  # circles cost, exact safety
RECT = CostSettings.from_config(ControllerConfig(cost=dict(footprint_model="rectangle")), ROBOT)


# --- an exact numpy reference: the rectangle against each occupied cell's square -----------


def _box_distance(p, half):
    d = np.maximum(np.abs(p) - half, 0.0)
    return np.hypot(d[..., 0], d[..., 1])


def reference_clearance(occupied: np.ndarray, pose) -> float:
    """Distance (m) from the footprint rectangle at ``pose`` to the union of the occupied cells'
    squares (0 when they overlap), by brute force in float64: for disjoint convex polygons the
    distance is attained at a vertex of one of them; overlap by separating axes."""
    x_min, x_max, hw = footprint_rectangle(ROBOT)
    rows, cols = np.nonzero(occupied)
    centres = np.stack([(cols + 0.5) * RES, (rows + 0.5) * RES], axis=-1)
    x, y, th = pose
    c, s = np.cos(th), np.sin(th)
    rot = np.array([[c, -s], [s, c]])
    hl = 0.5 * (x_max - x_min)
    centre = np.array([x, y]) + rot @ [0.5 * (x_min + x_max), 0.0]
    corners = centre + (footprint_corners(ROBOT) - [0.5 * (x_min + x_max), 0.0]) @ rot.T
    to_squares = _box_distance(corners[None] - centres[:, None], RES / 2).min(axis=1)
    square_corners = centres[:, None] + RES / 2 * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]])
    to_rect = _box_distance((square_corners - centre) @ rot, np.array([hl, hw])).min(axis=1)
    d = centres - centre
    local = d @ rot
    half_cell_on_axes = RES / 2 * (abs(c) + abs(s))
    separated = ((abs(d[:, 0]) > hl * abs(c) + hw * abs(s) + RES / 2)
                 | (abs(d[:, 1]) > hl * abs(s) + hw * abs(c) + RES / 2)
                 | (abs(local[:, 0]) > hl + half_cell_on_axes)
                 | (abs(local[:, 1]) > hw + half_cell_on_axes))
    dist = np.where(separated, np.minimum(to_squares, to_rect), 0.0)
    return float(dist.min())


def random_world(rng, shape=(70, 70), boxes=4):
    occupied = np.zeros(shape, bool)
    for _ in range(boxes):
        r, c = rng.integers(0, shape[0] - 2, 2)
        h, w = rng.integers(1, 8, 2)
        occupied[r:r + h, c:c + w] = True
    grid = OccupancyGrid(np.where(occupied, 100, 0).astype(np.int8), RES)
    return occupied, pack_sdf(signed_distance_field(grid))


def poses_near_corners(rng, occupied, n):
    """Poses with a convex corner of an occupied cell 0.5-8 cm outside a random point of the
    footprint's boundary (along the outward normal there, or the diagonal at a corner)."""
    rows, cols = np.nonzero(occupied)
    pick = rng.integers(0, len(rows), n)
    corner = np.stack([cols[pick] + rng.integers(0, 2, n), rows[pick] + rng.integers(0, 2, n)],
                      -1) * RES
    x_min, x_max, hw = footprint_rectangle(ROBOT)
    body = footprint_boundary(ROBOT, 40)[rng.integers(0, 40, n)]
    normal = np.stack([np.isclose(body[:, 0], x_max) * 1.0 - np.isclose(body[:, 0], x_min),
                       np.isclose(body[:, 1], hw) * 1.0 - np.isclose(body[:, 1], -hw)], -1)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    body = body + rng.uniform(0.005, 0.08, n)[:, None] * normal
    th = rng.uniform(-np.pi, np.pi, n)
    c, s = np.cos(th), np.sin(th)
    x = corner[:, 0] - (c * body[:, 0] - s * body[:, 1])
    y = corner[:, 1] - (s * body[:, 0] + c * body[:, 1])
    return np.stack([x, y, th], axis=-1)


@pytest.fixture(scope="module")
def cases():
    """(reference, exact, sampled) clearances on 12 random maps x 48 poses (half next to cell
    corners, half anywhere)."""
    rng = np.random.default_rng(19)
    exact_fn = jax.jit(lambda f, p: static_clearance(f, p, SETTINGS))
    sampled_fn = jax.jit(lambda f, p: jnp.min(footprint_clearance(f, p, RECT), axis=-1))
    out = []
    for _ in range(12):
        occupied, field = random_world(rng)
        anywhere = np.stack([rng.uniform(0.8, 2.7, 24), rng.uniform(0.8, 2.7, 24),
                             rng.uniform(-np.pi, np.pi, 24)], axis=-1)
        poses = np.concatenate([poses_near_corners(rng, occupied, 24), anywhere])
        got = np.asarray(exact_fn(field, jnp.asarray(poses, jnp.float32)))
        sampled = np.asarray(sampled_fn(field, jnp.asarray(poses, jnp.float32)))
        out += [(reference_clearance(occupied, p), g, s)
                for p, g, s in zip(poses, got, sampled, strict=True)]
    return np.array(out)


def test_exact_clearance_within_half_a_centimetre_of_the_reference(cases):
    ref, got, _ = cases.T
    reach = (SETTINGS.exact_window_cells - 0.5) * RES - np.hypot(0.4925, 0.277)
    near = ref < reach
    assert near.sum() > 200 and (ref == 0).sum() > 5 and ((ref > 0) & (ref < 0.05)).sum() > 30
    np.testing.assert_allclose(got[near & (ref > 0)], ref[near & (ref > 0)], atol=0.005)
    assert np.all(got[ref == 0] <= 0.0)  # touching is never reported as clear
    assert np.all(got[~near] >= reach - 1e-6)  # beyond the window: at least its reach


def test_far_poses_skip_the_exact_search_with_the_same_result():
    """The safety check skips the window search when the circles clear its reach by a cell
    (static_clearance's cond): one pose at a time, near and far, the same values as the search."""
    from jaxwheel.control.exact_clearance import rectangle_clearance

    rng = np.random.default_rng(7)
    checked = jax.jit(lambda f, p: static_clearance(f, p, SETTINGS))

    @jax.jit
    def searched(f, p):
        sampled = jnp.min(footprint_clearance(f, p, SETTINGS), axis=-1)
        return rectangle_clearance(f, p, SETTINGS.rectangle, SETTINGS.exact_window_cells, sampled)

    got, want = [], []
    for _ in range(3):
        occupied, field = random_world(rng, shape=(90, 90), boxes=3)
        poses = np.concatenate([poses_near_corners(rng, occupied, 10), np.stack(
            [rng.uniform(0.8, 3.7, 30), rng.uniform(0.8, 3.7, 30), rng.uniform(-3, 3, 30)], -1)])
        for p in jnp.asarray(poses[:, None, :], jnp.float32):
            got.append(float(checked(field, p)[0]))
            want.append(float(searched(field, p)[0]))
    got, want = np.array(got), np.array(want)
    reach = (SETTINGS.exact_window_cells - 0.5) * RES - np.hypot(0.4925, 0.277)
    assert (want >= reach + 0.1).sum() > 10 and (want < reach).sum() > 10  # both branches ran
    np.testing.assert_array_equal(got, want)


def test_sdf_sampled_boundary_error_is_what_the_docs_say(cases):
    """The rectangle cost's measure: within ~2.5 cm of the exact clearance (above it near a cell's
    convex corner, below in a concave one), as documented in cost.footprint_clearance."""
    ref, _, sampled = cases.T
    clear = (ref > 0) & (ref < 0.3)
    err = sampled[clear] - ref[clear]
    assert err.min() > -0.025 and err.max() < 0.03


def test_sampled_boundary_is_exact_along_a_wall():
    """A wall parallel to the chair's side (a door frame's face): the SDF-sampled rectangle
    sees the true distance, the circles 2.6 cm less."""
    occupied = np.zeros((60, 80), bool)
    occupied[40:, :] = True  # wall face at y = 2.0
    field = pack_sdf(signed_distance_field(OccupancyGrid(np.where(occupied, 100, 0)
                                                         .astype(np.int8), RES)))
    pose = jnp.asarray([[1.5, 2.0 - 0.277 - d, 0.0] for d in (0.03, 0.07, 0.1)], jnp.float32)
    rect = jnp.min(footprint_clearance(field, pose, RECT), axis=-1)
    np.testing.assert_allclose(rect, [0.03, 0.07, 0.1], atol=1e-3)
    np.testing.assert_allclose(static_clearance(field, pose, SETTINGS), [0.03, 0.07, 0.1],
                               atol=1e-4)
    circles = dataclasses.replace(SETTINGS, safety_model="circles")
    assert float(jnp.max(static_clearance(field, pose, circles) - rect)) < -0.02


def test_boundary_points_lie_on_the_rectangle_with_every_corner():
    pts = footprint_boundary(ROBOT, 40)
    x_min, x_max, hw = footprint_rectangle(ROBOT)
    on_x = np.isclose(pts[:, 0], x_min) | np.isclose(pts[:, 0], x_max)
    on_y = np.isclose(abs(pts[:, 1]), hw)
    assert len(pts) == 40 and np.all(on_x | on_y)
    for corner in footprint_corners(ROBOT):
        assert np.min(np.linalg.norm(pts - corner, axis=-1)) < 1e-12
    gaps = np.linalg.norm(pts - np.roll(pts, -1, axis=0), axis=-1)
    assert gaps.max() == pytest.approx(boundary_spacing(ROBOT, 40)) and gaps.max() < 0.08


def test_speed_margin_curve_numpy_and_jax():
    speeds = np.array([-0.4, -0.1, 0.0, 0.05, 0.1, 0.2, 0.3, 0.5])
    want = [0.05, 0.03, 0.03, 0.03, 0.03, 0.04, 0.05, 0.05]
    np.testing.assert_allclose(speed_margin(speeds, 0.05, 0.03, 0.1, 0.3), want, atol=1e-12)
    got = jax.jit(lambda s: speed_margin(s, 0.05, 0.03, 0.1, 0.3))(jnp.asarray(speeds))
    np.testing.assert_allclose(got, want, atol=1e-7)
    assert speed_margin(0.0, 0.02, 0.03, 0.1, 0.3) == pytest.approx(0.02)  # capped full margin
    assert footprint_speed(-0.1, 0.2, 0.8) == pytest.approx(0.26)


def _door_field():
    """A wall at x = 2.0-2.2 with a 0.80 m door centred on y = 1.5."""
    occupied = np.zeros((60, 80), bool)
    occupied[:22, 40:44] = True  # y < 1.1
    occupied[38:, 40:44] = True  # y >= 1.9
    grid = OccupancyGrid(np.where(occupied, 100, 0).astype(np.int8), RES)
    return pack_sdf(signed_distance_field(grid))


def test_safety_check_follows_the_speed_curve():
    """Entering a 0.80 m door 4 cm off centre (8.3 cm on the near side) passes; 8.5 cm off
    centre (3.8 cm) passes at creep speed (3 cm required) but not at full speed (5 cm); 11 cm
    off centre (1.3 cm) fails at any speed."""
    field = _door_field()
    no_people = MovingObstacles(jnp.zeros((1, 16, 2)), jnp.zeros(1), jnp.zeros(1))

    def check(offset, speed):
        t = np.arange(16) * 0.1
        states = np.stack([1.2 + speed * t, np.full(16, 1.5 + offset), np.zeros(16)], -1)
        safe, clear, _ = check_predictions(field, no_people, jnp.asarray(states, jnp.float32),
                                           SETTINGS, 15, 0.05, 0.01)
        return bool(safe), float(clear)

    assert check(0.04, 0.08) == (True, pytest.approx(0.083, abs=2e-3))
    assert check(0.085, 0.08)[0]  # 0.038 m: enough at creep speed ...
    assert not check(0.085, 0.3)[0]  # ... not at full speed
    assert not check(0.11, 0.05)[0]


def test_cost_margin_shrinks_with_speed(robot):
    """The obstacle term of a pose held 0.10 m from a wall (its circles 0.074 m): 0 when
    standing still (margin 0.03), positive at full speed (0.08)."""
    from jaxwheel.control.cost import CostWeights, MPCProblem, cost_terms
    from tests.control.conftest import make_sdf

    cfg = ControllerConfig(horizon=5, safety=dict(horizon_s=0.5))
    s = CostSettings.from_config(cfg, robot)
    field = pack_sdf(make_sdf(boxes=[(0.0, 12.0, 2.0, 6.0)]))
    x0 = jnp.asarray([1.0, 2.0 - 0.277 - 0.10, 0.0])
    problem = MPCProblem(
        x0=x0, u_prev=jnp.zeros(2), reference=jnp.zeros((6, 3)), via_poses=jnp.zeros((3, 3)),
        via_mask=jnp.zeros(3), field=field, state_lo=jnp.full(2, -99.0),
        state_hi=jnp.full(2, 99.0),
        moving=MovingObstacles(jnp.zeros((1, 6, 2)), jnp.zeros(1), jnp.zeros(1)),
        weights=CostWeights.from_config(cfg.weights))
    still = cost_terms(jnp.zeros((5, 2)), problem, problem.weights, s)["obstacle"]
    fast = cost_terms(jnp.tile(jnp.asarray([0.35, 0.0]), (5, 1)), problem, problem.weights,
                      s)["obstacle"]
    assert float(still) == 0.0 and float(fast) > 0.0


@pytest.mark.parametrize(("section", "change", "field"), [
    ("safety", {"min_margin": -0.01}, "safety.min_margin"),
    ("safety", {"min_margin": 0.06}, "safety.min_margin"),
    ("safety", {"creep_speed": 0.3, "full_speed": 0.3}, "safety.full_speed"),
    ("cost", {"min_obstacle_margin": 0.09}, "cost.min_obstacle_margin"),
    ("cost", {"footprint_model": "disc"}, "cost.footprint_model"),
    ("cost", {"footprint_points": 3}, "cost.footprint_points"),
])
def test_bad_margin_sections_name_the_field(section, change, field):
    with pytest.raises(ConfigError, match=rf"^{field}: "):
        ControllerConfig(**{section: change})


@pytest.mark.parametrize(("section", "change", "field"), [
    ("safety", {"margin": 0.25, "min_margin": 0.03}, "controller.safety.margin"),
    ("cost", {"obstacle_margin": 0.3, "min_obstacle_margin": 0.26},
     "controller.cost.obstacle_margin"),
])
def test_margins_at_the_inscribed_radius_are_refused(section, change, field):
    """The WHILL's inscribed radius is 0.25 m (the rear edge): no passage is left."""
    cfg = ControllerConfig(**{section: change})
    with pytest.raises(ConfigError, match=rf"^{field}: must be below the footprint's inscribed "
                                          r"radius 0\.250 m"):
        CostSettings.from_config(cfg, ROBOT)
