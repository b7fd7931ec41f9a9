"""Moving people: route motion, ray-vs-disc ranges, and the LiDAR tracker."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from omegaconf import OmegaConf
from scipy.spatial import cKDTree

from jaxwheel.maps.grid import OCCUPIED, OccupancyGrid
from jaxwheel.maps.io import load_map
from jaxwheel.maps.lidar import raycast
from jaxwheel.sim import people

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
ANGLES = np.deg2rad(np.arange(-180.0, 180.0, 0.5)).astype(np.float32)


def _reference_position(route, speed, delay, t):
    """Walk the polyline step by step (independent of the vectorised code)."""
    pts = np.asarray(route, float)
    left = max(t - delay, 0.0) * speed
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        seg = float(np.linalg.norm(b - a))
        if left <= seg:
            return a + (b - a) * (left / seg)
        left -= seg
    return pts[-1]


ROUTE = [[0.0, 0.0], [3.0, 0.0], [3.0, 2.0], [1.0, 4.0]]


def test_route_positions_and_velocities():
    specs = [{"route": ROUTE, "speed": 0.9, "radius": 0.3, "start_delay_s": 1.5},
             {"route": [[5.0, 5.0], [5.0, 1.0]], "speed": 1.2, "radius": 0.2}]
    routes = people.make_routes(specs)
    times = np.linspace(0.0, 15.0, 301)
    xy, vel = (np.asarray(a) for a in people.route_state(routes, times))
    assert xy.shape == (301, 2, 2) and vel.shape == (301, 2, 2)
    for k, t in enumerate(times):
        np.testing.assert_allclose(xy[k, 0], _reference_position(ROUTE, 0.9, 1.5, t), atol=1e-4)
        np.testing.assert_allclose(xy[k, 1], _reference_position(specs[1]["route"], 1.2, 0, t),
                                   atol=1e-4)
    # Velocity = derivative of position (central differences away from corners and stops).
    h = 1e-3
    for t in (2.0, 4.5, 7.0):
        fd = (np.asarray(people.route_state(routes, t + h)[0])
              - np.asarray(people.route_state(routes, t - h)[0])) / (2 * h)
        np.testing.assert_allclose(np.asarray(people.route_state(routes, t)[1]), fd, atol=2e-2)
    speed = np.linalg.norm(vel[:, 0], axis=-1)
    length = 3.0 + 2.0 + math.hypot(2.0, 2.0)
    walking = (times > 1.5) & (times < 1.5 + length / 0.9)
    np.testing.assert_allclose(speed[walking], 0.9, atol=1e-4)
    assert np.all(speed[times > 1.5 + length / 0.9 + 0.01] == 0.0)  # stands at the end
    assert np.all(speed[times < 1.5] == 0.0)  # waits for its delay


def test_loop_walks_back_and_forth():
    routes = people.make_routes([{"route": [[0.0, 0.0], [2.0, 0.0]], "speed": 1.0,
                                  "loop": True}])
    xy, vel = (np.asarray(a)[:, 0] for a in people.route_state(routes, np.array([1.0, 3.0, 5.0])))
    np.testing.assert_allclose(xy, [[1.0, 0.0], [1.0, 0.0], [1.0, 0.0]], atol=1e-5)
    np.testing.assert_allclose(vel[:, 0], [1.0, -1.0, 1.0], atol=1e-5)


def test_seeded_jitter_is_reproducible():
    specs = [{"route": ROUTE, "speed": 1.0}]
    a = people.make_routes(specs, seed=3, speed_jitter=0.1, delay_jitter_s=1.0)
    b = people.make_routes(specs, seed=3, speed_jitter=0.1, delay_jitter_s=1.0)
    c = people.make_routes(specs, seed=4, speed_jitter=0.1, delay_jitter_s=1.0)
    assert float(a.speed[0]) == float(b.speed[0]) != float(c.speed[0])
    assert 0.9 <= float(a.speed[0]) <= 1.1 and 0.0 <= float(a.delay[0]) <= 1.0


def test_bad_route_is_refused():
    with pytest.raises(ValueError, match=r"people\[0\].route"):
        people.make_routes([{"route": [[0.0, 0.0]], "speed": 1.0}])
    with pytest.raises(ValueError, match=r"people\[0\].speed"):
        people.make_routes([{"route": ROUTE, "speed": -1.0}])


def _march(sensor, angle, centres, radii, range_max, step=1e-3):
    s = np.arange(0.0, range_max, step)
    pts = sensor[:2] + s[:, None] * np.array([math.cos(sensor[2] + angle),
                                              math.sin(sensor[2] + angle)])
    inside = np.any(np.hypot(*(pts[:, None] - centres[None]).transpose(2, 0, 1)) <= radii, axis=1)
    return float(s[np.argmax(inside)]) if inside.any() else range_max


@given(cx=st.floats(-3, 3), cy=st.floats(-3, 3), r=st.floats(0.1, 0.6), th=st.floats(-3.1, 3.1))
def test_disc_ranges_against_ray_marching(cx, cy, r, th):
    sensor = np.array([0.2, -0.1, th])
    centres = np.array([[cx, cy], [cx + 1.5, cy - 0.5]])
    radii = np.array([r, 0.25])
    if np.any(np.hypot(*(centres - sensor[:2]).T) <= radii + 0.01):
        return  # sensor (almost) inside a disc: covered by test_sensor_inside_disc
    angles = np.linspace(-math.pi, math.pi, 41, endpoint=False)
    got = np.asarray(people.disc_ranges(sensor, angles, centres, radii, 6.0))
    ref = np.array([_march(sensor, a, centres, radii, 6.0) for a in angles])
    # Skip beams grazing a disc (within 1 mm of tangent): float32 vs the marching step decides.
    d = np.stack([np.cos(th + angles), np.sin(th + angles)], -1)
    rel = centres - sensor[:2]
    perp = np.abs(d[:, None, 0] * rel[None, :, 1] - d[:, None, 1] * rel[None, :, 0])
    grazing = np.any((np.abs(perp - radii) < 1e-3) & ((d @ rel.T) > 0), axis=1)
    np.testing.assert_allclose(got[~grazing], ref[~grazing], atol=3e-3)


def test_sensor_inside_disc_and_occlusion_is_min():
    sensor = np.array([0.0, 0.0, 0.0])
    inside = np.asarray(people.disc_ranges(sensor, ANGLES, np.array([[0.1, 0.0]]), np.array([0.3]),
                                           20.0))
    assert np.all(inside == 0.0)
    grid_ranges = np.full(ANGLES.shape, 5.0, np.float32)
    grid_ranges[:10] = 0.5
    out = people.occlude_ranges(grid_ranges, sensor, ANGLES, np.array([[2.0, 0.0]]),
                                np.array([0.25]), 0.1, 20.0)
    front = np.argmin(np.abs(ANGLES))
    assert out[front] == pytest.approx(1.75, abs=1e-5)  # the person in front
    np.testing.assert_array_equal(out[:10], 0.5)  # nearer walls stay
    assert out.dtype == np.float32


@pytest.fixture(scope="module")
def room() -> OccupancyGrid:
    data = np.full((160, 240), 0, np.int8)  # 12 x 8 m room with walls and a pillar
    data[:3], data[-3:], data[:, :3], data[:, -3:] = OCCUPIED, OCCUPIED, OCCUPIED, OCCUPIED
    data[100:110, 60:70] = OCCUPIED
    return OccupancyGrid(data, 0.05, (-6.0, -4.0, 0.0))


def _scan(room, sensor, centres, radii, noise=0.0, rng=None):
    occ = room.data >= 50
    ranges = np.asarray(raycast(occ, np.asarray(room.origin, np.float32), room.resolution,
                                np.asarray(sensor, np.float32), ANGLES, 0.1, 20.0))
    if noise:
        ranges = ranges + rng.normal(0.0, noise, ranges.shape).astype(np.float32)
    return people.occlude_ranges(ranges, sensor, ANGLES, centres, radii, 0.1, 20.0)


def test_tracker_estimates_walking_people(room):
    rng = np.random.default_rng(0)
    specs = [{"route": [[-4.0, -2.0], [4.0, 2.0]], "speed": 1.0, "radius": 0.25},
             {"route": [[3.0, -3.0], [3.0, 3.0]], "speed": 0.6, "radius": 0.3}]
    crowd = people.Crowd(specs, speed_jitter=0.0, delay_jitter_s=0.0)
    dt = 0.1
    for k in range(20):
        t = k * dt
        sensor = np.array([-1.0 + 0.3 * t, -1.5, 0.2])  # the chair drives while scanning
        xy = crowd.positions(t)
        ranges = _scan(room, sensor, xy, crowd.radii, noise=0.01, rng=rng)
        crowd.observe(t, ranges, ANGLES, sensor, room, 0.1, 20.0)
    tracks = crowd.tracker.confirmed()
    assert len(tracks) == 2  # walls and the pillar are explained by the static map
    xy, vel = crowd.state(19 * dt)
    for i in range(2):
        tr = min(tracks, key=lambda tr, i=i: np.linalg.norm(tr.position - xy[i]))
        assert np.linalg.norm(tr.velocity - vel[i]) < 0.2
        assert np.linalg.norm(tr.position - xy[i]) < 0.1
        assert abs(tr.radius - crowd.radii[i]) < 0.1
    centres, radii = crowd.tracked_predictions(19 * dt, 30, 0.1)
    assert centres.shape == (2, 31, 2) and radii.shape == (2,)
    # Constant-velocity predictions: 3 s ahead lies within 0.6 m of the true future position.
    future = crowd.positions(19 * dt + 3.0)
    for i in range(2):
        assert np.min(np.linalg.norm(centres[:, -1] - future[i], axis=-1)) < 0.6


def test_tracker_needs_confirmation_and_forgets(room):
    tracker = people.PeopleTracker(people.TrackerConfig(min_hits=3, max_missed_s=0.5))
    sensor = np.array([0.0, 0.0, 0.0])
    person = np.array([[2.0, 0.0]])
    for k in range(2):
        ranges = _scan(room, sensor, person, np.array([0.25]))
        tracker.update_from_scan(k * 0.1, ranges, ANGLES, sensor, room, 0.1, 20.0)
    assert tracker.confirmed() == [] and len(tracker.tracks) == 1
    ranges = _scan(room, sensor, person, np.array([0.25]))
    tracker.update_from_scan(0.2, ranges, ANGLES, sensor, room, 0.1, 20.0)
    assert len(tracker.confirmed()) == 1
    assert np.linalg.norm(tracker.confirmed()[0].velocity) < 0.2  # standing still
    empty = _scan(room, sensor, np.zeros((0, 2)), np.zeros(0))
    tracker.update_from_scan(1.0, empty, ANGLES, sensor, room, 0.1, 20.0)
    assert tracker.tracks == []
    centres, radii = tracker.predictions(1.0, 10, 0.1)
    assert centres.shape == (0, 11, 2) and radii.shape == (0,)


def test_oracle_predictions_follow_true_motion():
    crowd = people.Crowd([{"route": [[0.0, 0.0], [10.0, 0.0]], "speed": 1.0}], tracking="oracle",
                         speed_jitter=0.0, delay_jitter_s=0.0)
    centres, radii = crowd.tracked_predictions(1.0, 5, 0.2)
    np.testing.assert_allclose(centres[0, :, 0], 1.0 + 0.2 * np.arange(6), atol=1e-5)
    assert radii.tolist() == [0.25]


def test_scenario_people_walk_in_free_space():
    cfg = OmegaConf.load(CONFIGS / "scenario" / "corridor_people.yaml")
    grid = load_map(CONFIGS / cfg.map.path)
    specs = OmegaConf.to_container(cfg.sim.people)
    assert 2 <= len(specs) <= 3
    routes = people.make_routes(specs)
    xy = np.asarray(people.route_state(routes, np.arange(0.0, 60.0, 0.1)))[0]
    walls = cKDTree(grid.cell_to_world(np.argwhere(grid.occupied_mask())))
    for p, spec in enumerate(specs):
        assert 0.5 <= spec["speed"] <= 1.2
        d, _ = walls.query(xy[:, p])
        # Disc vs cell squares: centre distance minus half a cell diagonal.
        assert np.min(d) - grid.resolution / math.sqrt(2) > spec["radius"], f"person {p}"


def test_crowd_tracks_from_occluded_scans_alone(room):
    """The loop may only call occlude_scan and tracked_predictions: the tracker still runs."""
    crowd = people.Crowd([{"route": [[-3.0, 1.0], [3.0, 1.0]], "speed": 0.8}], speed_jitter=0.0,
                         delay_jitter_s=0.0)
    sensor = np.array([0.0, -1.0, 0.0])
    occ = room.data >= 50
    grid_ranges = np.asarray(raycast(occ, np.asarray(room.origin, np.float32), room.resolution,
                                     sensor.astype(np.float32), ANGLES, 0.1, 20.0))
    for k in range(15):
        t = 0.1 * k
        crowd.occlude_scan(grid_ranges, ANGLES, sensor, crowd.positions(t), 20.0)
        centres, radii = crowd.tracked_predictions(t, 10, 0.1)
    assert centres.shape == (1, 11, 2)
    np.testing.assert_allclose(crowd.tracker.confirmed()[0].velocity, [0.8, 0.0], atol=0.2)


def test_tracker_with_a_map_built_from_the_same_scans(room):
    """As in the simulator: the chair's mapper inserts each scan (it may mark the person's cells
    occupied) before the tracker sees it with the mapper's map as background."""
    from jaxwheel.maps.mapper import OccupancyMapper

    mapper = OccupancyMapper(room, angles=ANGLES)
    crowd = people.Crowd([{"route": [[-3.0, 1.5], [4.0, 1.5]], "speed": 0.9}],
                         speed_jitter=0.0, delay_jitter_s=0.0)
    sensor = np.array([-1.0, -1.0, 0.3])
    for k in range(40):
        t = 0.1 * k
        ranges = _scan(room, sensor, crowd.positions(t), crowd.radii)
        mapper.update(ranges, sensor)
        crowd.observe(t, ranges, ANGLES, sensor, mapper.grid(), 0.1, 20.0)
    tracks = crowd.tracker.confirmed()
    _, vel = crowd.state(3.9)
    moving = [tr for tr in tracks if np.linalg.norm(tr.velocity) > 0.3]
    assert len(moving) == 1
    np.testing.assert_allclose(moving[0].velocity, vel[0], atol=0.2)
    # Walls first seen in this run became background after static_age_s: no tracks on them.
    assert len(tracks) == 1


def test_background_needs_cells_occupied_for_static_age():
    tracker = people.PeopleTracker(people.TrackerConfig(static_age_s=1.0))
    data = np.zeros((20, 20), np.int8)
    data[0] = OCCUPIED  # occupied when the map is first seen: background at once
    grid = OccupancyGrid(data.copy(), 0.05)
    assert tracker.background(0.0, grid)[0].all()
    data[10, 10] = OCCUPIED  # newly occupied at t = 0.5
    for t, expect in ((0.5, False), (1.2, False), (1.6, True)):
        assert tracker.background(t, OccupancyGrid(data.copy(), 0.05))[10, 10] == expect
    data[10, 10] = 0  # freed, then occupied again: the age restarts
    tracker.background(1.7, OccupancyGrid(data.copy(), 0.05))
    data[10, 10] = OCCUPIED
    assert not tracker.background(2.0, OccupancyGrid(data.copy(), 0.05))[10, 10]
