"""3-D worlds, the simulated RS-Helios and the cloud -> 2-D grid pipeline (issue 20 items 1-3)."""

import jax
import numpy as np
import pytest

from jaxwheel.errors import ConfigError
from jaxwheel.maps import lidar
from jaxwheel.maps.grid import OccupancyGrid
from jaxwheel.robot import WheelchairParams
from jaxwheel.sim.config import SimConfig
from jaxwheel.sim.helios import HeliosScanner, bind_scanner, make_scanner, with_body
from jaxwheel.sim.objects3d import parse_objects3d, slice_mask
from jaxwheel.sim.suite import parse_entry

TABLE = [
    {"type": "box", "center": [2.5, 0.0], "size": [0.8, 1.8], "yaw": 0.0, "z": [0.72, 0.76]},
    {"type": "cylinder", "center": [2.15, -0.85], "radius": 0.03, "z": [0.0, 0.72]},
]
KERB = [{"type": "box", "center": [2.5, 0.0], "size": [0.3, 1.0], "z": [0.0, 0.08]}]


def room() -> OccupancyGrid:
    """A 6 m x 4 m walled room, x in [-1, 5], y in [-2, 2]."""
    d = np.zeros((80, 120), np.int8)
    d[0, :] = d[-1, :] = d[:, 0] = d[:, -1] = 100
    return OccupancyGrid(d, 0.05, (-1.0, -2.0, 0.0))


@pytest.fixture(scope="module")
def setup():
    sim, robot = SimConfig(), WheelchairParams()
    sim.lidar.model = "helios"
    scanner = make_scanner(sim, robot, type("Planar", (), {"angles": np.asarray(
        lidar.beam_angles(sim.lidar))})())
    return sim, robot, scanner


@pytest.mark.parametrize("entry, message", [
    ({"type": "sphere", "center": [0, 0], "z": [0, 1]}, "objects3d[1]: type must be one of"),
    ({"type": "box", "center": [0, 0], "size": [0.5, -1.0], "z": [0, 1]}, "objects3d[1]: size"),
    ({"type": "box", "center": [0, 0], "size": [1, 1], "z": [0.8, 0.7]}, "z_min <= z_max"),
    ({"type": "cylinder", "center": [0, 0], "radius": 0.0, "z": [0, 1]}, "radius must be > 0"),
    ({"type": "cylinder", "center": [0, 0], "radius": 0.1, "z": [0, 1], "yaw": 1.0}, "unknown keys"),
])
def test_bad_objects_name_the_scenario_and_entry(entry, message):
    with pytest.raises(ConfigError, match=r"scenario demo: objects3d\[1\]") as err:
        parse_objects3d([KERB[0], entry], "scenario demo: ")
    assert message in str(err.value)
    spec = parse_entry({"name": "demo", "map": "m.yaml", "start": [0, 0, 0], "goal": [1, 0, 0],
                        "objects3d": [KERB[0], entry]}, 4, ".")
    assert "suite[4] (demo): objects3d[1]" in spec.error and message in spec.error


def test_body_collision_uses_the_height_profile():
    sim, robot = SimConfig(), WheelchairParams()
    grid = room()
    from jaxwheel.sim.collision import CollisionChecker

    walls = CollisionChecker(grid, robot, sim.clearance_window_m)
    table = with_body(walls, parse_objects3d(TABLE[:1], ""), sim, robot)
    # Table top x in [2.1, 2.9]: the footrest (x 0.50..0.735, 0.30 m) fits under it, the seat
    # section (0.10..0.50, 0.75 m) does not.
    assert not table.check([2.1 - 0.55, 0.0, 0.0])[0]
    assert table.check([2.1 - 0.45, 0.0, 0.0])[0]
    assert table.check([2.1 - 0.80, 0.0, 0.0])[1] == pytest.approx(0.80 - 0.50, abs=1e-9)
    kerb = with_body(walls, parse_objects3d(KERB, ""), sim, robot)
    assert kerb.check([2.35 - 0.725, 0.0, 0.0])[0]  # the footrest reaches the floor
    hit, clearance = kerb.check([2.35 - 0.755, 0.0, 0.0])
    assert not hit and clearance == pytest.approx(0.02, abs=1e-9)


def test_planar_slice_sees_only_what_its_plane_cuts():
    objects = parse_objects3d(TABLE, "")
    geom = room().geometry
    assert not slice_mask(objects, 0.8, geom).any()  # the planar scan at the mount height
    assert slice_mask(objects, 0.74, geom).sum() == pytest.approx(17 * 37, rel=0.1)
    assert slice_mask(objects, 0.3, geom).sum() >= 1  # a leg


def test_cloud_format_seeded_and_self_occluded(setup):
    sim, robot, scanner = setup
    bind_scanner(scanner, room(), (), robot)
    key = jax.random.PRNGKey(3)
    pose = np.array([0.0, 0.0, 0.0])
    a, b, c = (scanner.cloud(key, s, pose) for s in (5, 5, 6))
    assert a.points.shape == (32 * 1800, 3) and a.points.dtype == np.float32
    assert np.array_equal(a.points, b.points, equal_nan=True)
    assert not np.array_equal(a.points, c.points, equal_nan=True)
    nan_rows = np.isnan(a.points).any(axis=1)
    assert nan_rows.any() and np.isnan(a.points[nan_rows]).all()  # whole rows, none partial
    base = a.points[~nan_rows] @ a.lidar_to_base[:3, :3].T + a.lidar_to_base[:3, 3]
    on_body = (base[:, 0] > -0.3) & (base[:, 0] < 0.8) & (np.abs(base[:, 1]) < 0.33)
    assert on_body.sum() > 1000  # the chair hides part of the view
    floor = np.abs(base[:, 2]) < 0.04
    assert floor.sum() > 5000
    # The self-filter and the ground removal leave only the walls: at least 1.0 m from the
    # chair in this room (its walls are >= 1.0 m from the footprint).
    kept = scanner.to_grid.obstacle_mask(a.points)
    walls = a.points[kept] @ a.lidar_to_base[:3, :3].T + a.lidar_to_base[:3, 3]
    assert len(walls) > 1000 and np.all((walls[:, 0] > 3.9) | (walls[:, 0] < -0.9)
                                        | (np.abs(walls[:, 1]) > 1.85))
    # Straight back the chair's backrest hides everything: no information (NaN), not "free to
    # range_max" (the mapper would clear the wall behind the chair).
    ranges = scanner.to_grid.scan(a.points)
    assert np.isnan(ranges[0]) and np.isfinite(ranges[360]) and np.isfinite(ranges[180])


@pytest.mark.parametrize("objects, nearest", [(TABLE[:1], 2.1), (KERB, 2.35)])
def test_flattened_scan_sees_overhangs_and_kerbs(setup, objects, nearest):
    sim, robot, scanner = setup
    bind_scanner(scanner, room(), parse_objects3d(objects, ""), robot)
    pose = np.array([0.3, 0.0, 0.0])
    frame = scanner.cloud(jax.random.PRNGKey(0), 0, pose)
    ranges = scanner.to_grid.scan(frame.points)
    # The sensor's fixed azimuths give the same bins without the atan2 (the sim's fast path).
    assert np.array_equal(ranges, scanner.to_grid.scan(frame.points, scanner.row_bins),
                          equal_nan=True)
    ahead = ranges[len(ranges) // 2]  # beam 360: straight ahead (angle 0)
    sensor_x = pose[0] + robot.lidar_x
    assert ahead == pytest.approx(nearest - sensor_x, abs=0.06)
    empty = HeliosScanner(sim.lidar.helios, scanner.angles, robot, scanner.sections, 1.7)
    bind_scanner(empty, room(), (), robot)
    bare = scanner.to_grid.scan(empty.cloud(jax.random.PRNGKey(0), 0, pose).points)
    assert bare[len(bare) // 2] > 4.0  # without the object: the far wall


def test_rate_must_be_whole_control_periods():
    sim, robot = SimConfig(), WheelchairParams()
    sim.lidar.model = "helios"
    sim.lidar.helios.rate_hz = 3.0
    with pytest.raises(ConfigError, match="rate_hz"):
        make_scanner(sim, robot, type("Planar", (), {"angles": np.zeros(720)})())


def test_contact_names_the_object_and_section():
    sim, robot = SimConfig(), WheelchairParams()
    from jaxwheel.sim.collision import CollisionChecker

    walls = CollisionChecker(room(), robot, sim.clearance_window_m)
    table = with_body(walls, parse_objects3d(TABLE, ""), sim, robot)
    assert table.check([2.1 - 0.45, 0.0, 0.0])[0]
    assert table.contact.startswith("objects3d[0] (a box, z 0.72-0.76 m) with the body section x 0.1..0.5")
    assert not table.check([0.0, 0.0, 0.0])[0] and table.contact == ""


class _Straight:
    """Drives straight at 0.3 m/s whatever it is told (no MPC to compile)."""

    name = "straight"

    def reset(self):
        pass

    def set_plan(self, path):
        pass

    def compute(self, inp):
        from jaxwheel.control.interface import ControlOutput

        return ControlOutput(command=np.array([0.3, 0.0]))


@pytest.mark.parametrize("model", ["helios", "planar"])
def test_episode_maps_the_kerb_only_with_the_3d_lidar(model):
    from jaxwheel.planning import PlannerConfig
    from jaxwheel.sim.episode import Navigator

    sim = SimConfig(time_limit_s=8.0)
    sim.lidar.model = model
    nav = Navigator(WheelchairParams(), sim, PlannerConfig(), controller=_Straight())
    rec = nav.run(room(), [0.0, 0.0, 0.0], [[4.0, 0.0, 0.0]], objects3d=KERB, keep_scans=False)
    s = rec.summary
    assert s.outcome == "collision" and "objects3d[0] (a box, z 0-0.08 m)" in s.message
    # The kerb's face at x = 2.35 m: the nose (x_max 0.735) stopped there.
    assert rec.pose_true[-1, 0] == pytest.approx(2.35 - 0.735, abs=0.04)
    kerb_cells = slice_mask(parse_objects3d(KERB, ""), 0.04, rec.known_map.geometry)
    occupied = rec.known_map.occupied_mask()[kerb_cells].mean()
    assert occupied > 0.2 if model == "helios" else occupied == 0.0


def test_flattened_walls_are_not_pulled_short_by_the_noise(setup):
    import copy

    sim, robot, scanner = setup
    bind_scanner(scanner, room(), (), robot)
    pose = np.array([1.0, 0.0, 0.0])
    frame = scanner.cloud(jax.random.PRNGKey(1), 0, pose)
    sx, sy = pose[0] + robot.lidar_x, robot.lidar_y
    angles = scanner.angles
    # The room's walls' faces: x = 4.95 ahead, y = +-1.95 to the sides.
    ahead = np.abs(angles) < np.radians(60)
    a = angles[ahead]
    side = np.where(np.sin(a) > 0, (1.95 - sy) / np.maximum(np.sin(a), 1e-9),
                    (-1.95 - sy) / np.minimum(np.sin(a), -1e-9))
    exact = np.minimum((4.95 - sx) / np.cos(a), side)
    nearest_only = copy.copy(scanner.to_grid)
    nearest_only.cluster_m = 0.0
    err = scanner.to_grid.scan(frame.points, scanner.row_bins)[ahead] - exact
    err0 = nearest_only.scan(frame.points, scanner.row_bins)[ahead] - exact
    assert abs(np.mean(err)) < 0.004 and np.mean(err0) < -0.01  # the nearest of ~50: -2 sigma
