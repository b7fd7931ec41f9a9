"""A simulated RS-Helios 5515: 32 rings of a 3-D LiDAR on the true world (issue 20).

``sim.lidar.model=helios`` (``sim.lidar.helios`` holds the sensor's numbers). One frame is
``rings`` elevations evenly across [elevation_min_deg, elevation_max_deg] times a full turn in
``azimuth_step_deg`` steps, cast from the sensor at the robot's LiDAR mount (``robot.lidar_x``,
``lidar_y``, ``lidar_z``, ``lidar_yaw``) against:

- the 2-D map's occupied cells as full-height walls (one 2-D cast per azimuth, shared by every
  ring: a wall's horizontal distance does not depend on the elevation);
- the floor (z = 0) and an optional ceiling (``ceiling_height``);
- the world's ``objects3d`` (:mod:`jaxwheel.sim.objects3d`), people as upright cylinders;
- the chair's own body (``sim.body`` sections at the true pose): self-occlusion, the returns
  from it are in the cloud (a self-filter removes them, :mod:`jaxwheel.maps.cloud`).

Range noise N(0, noise_std) on every return; returns nearer than ``range_min`` or farther than
``range_max`` and rays that hit nothing are NaN rows, as the rslidar driver sends them.

The interface the localiser uses (kept stable, docs/sensing.md): :meth:`HeliosScanner.cloud`
returns a :class:`CloudFrame`, the (N, 3) float32 points in the LiDAR frame (x forward, z up,
level with base_link; NaN rows for missing returns) and the lidar -> base_link transform; the
simulator's sense stage keeps the latest one in ``EpisodeState.cloud``.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numba
import numpy as np

from jaxwheel import numba_cache  # noqa: F401  (kernels cached by source tree)
from jaxwheel.maps.config import HeliosConfig
from jaxwheel.sim.objects3d import BodySection, Object3D, pack_objects

_INF = np.inf


class CloudFrame(NamedTuple):
    """One LiDAR frame. ``points[i * rings + k]`` is azimuth step i (counter-clockwise from the
    sensor's -x axis, like the planar scan's beam 0 at -180 deg), ring k (lowest first)."""

    points: np.ndarray  # (N, 3) float32, LiDAR frame; NaN rows: no return
    lidar_to_base: np.ndarray  # (4, 4) float64 homogeneous transform, LiDAR -> base_link
    t: float  # s, simulation time of the frame
    rings: int


def lidar_to_base_transform(robot: Any) -> np.ndarray:
    """(4, 4) transform of the LiDAR frame in base_link (mount x, y, z, yaw)."""
    c, s = math.cos(robot.lidar_yaw), math.sin(robot.lidar_yaw)
    return np.array([[c, -s, 0.0, robot.lidar_x], [s, c, 0.0, robot.lidar_y],
                     [0.0, 0.0, 1.0, robot.lidar_z], [0.0, 0.0, 0.0, 1.0]])


def ring_elevations(cfg: HeliosConfig) -> np.ndarray:
    """The rings' elevations (rad), lowest first."""
    return np.radians(np.linspace(cfg.elevation_min_deg, cfg.elevation_max_deg, cfg.rings))


def azimuths(cfg: HeliosConfig) -> np.ndarray:
    """The azimuth steps (rad, sensor frame) of a full turn from -180 deg."""
    n = int(round(360.0 / cfg.azimuth_step_deg))
    return -math.pi + np.arange(n) * (2 * math.pi / n)


@numba.njit(cache=True, nogil=True, inline="always")
def _box_interval(px, py, ca, sa, b):
    """Horizontal distances (s_in, s_out) of a horizontal ray through a yawed box's outline
    (row b: cx, cy, cos, sin, hx, hy, z0, z1); s_in > s_out: missed."""
    rx, ry = px - b[0], py - b[1]
    o = (b[2] * rx + b[3] * ry, -b[3] * rx + b[2] * ry)
    d = (b[2] * ca + b[3] * sa, -b[3] * ca + b[2] * sa)
    h = (b[4], b[5])
    s0, s1 = 0.0, _INF
    for j in range(2):
        if abs(d[j]) < 1e-12:
            if abs(o[j]) > h[j]:
                return _INF, 0.0
            continue
        ta, tb = (-h[j] - o[j]) / d[j], (h[j] - o[j]) / d[j]
        s0, s1 = max(s0, min(ta, tb)), min(s1, max(ta, tb))
    return s0, s1


@numba.njit(cache=True, nogil=True, inline="always")
def _circle_interval(px, py, ca, sa, c):
    """(s_in, s_out) of a horizontal ray through a cylinder's circle (row c: cx, cy, r, ...)."""
    rx, ry = px - c[0], py - c[1]
    bq = rx * ca + ry * sa
    disc = bq * bq - (rx * rx + ry * ry - c[2] * c[2])
    if disc < 0.0:
        return _INF, 0.0
    q = math.sqrt(disc)
    return max(-bq - q, 0.0), -bq + q


@numba.njit(cache=True, nogil=True, inline="always")
def _z_entry(s0, s1, pz, tan_e, z0, z1):
    """First horizontal distance in [s0, s1] where the ray (height pz + s tan_e) is in [z0, z1]."""
    if abs(tan_e) < 1e-12:
        return s0 if z0 <= pz <= z1 else _INF
    a, b = (z0 - pz) / tan_e, (z1 - pz) / tan_e
    lo, hi = max(s0, min(a, b)), min(s1, max(a, b))
    return lo if lo <= hi else _INF


@numba.njit(cache=True, nogil=True)
def _cast_frame(px, py, pz, yaw, az, wall_h, ce, tan_e, boxes, cyls, ceiling, out):
    """3-D ranges (n_az * n_el,) of every ray (inf: no hit) against the walls (full height, at
    ``wall_h`` horizontally), floor, ceiling and objects. An object's outline is crossed at the
    same horizontal distances by every ring of an azimuth: those are found once per azimuth."""
    n_el, n_obj = ce.shape[0], boxes.shape[0] + cyls.shape[0]
    s_in, s_out = np.empty(n_obj), np.empty(n_obj)
    z_lo, z_hi = np.empty(n_obj), np.empty(n_obj)
    for i in range(az.shape[0]):
        a = yaw + az[i]
        ca, sa = math.cos(a), math.sin(a)
        m = 0
        for b in range(boxes.shape[0]):
            s0, s1 = _box_interval(px, py, ca, sa, boxes[b])
            if s0 <= s1 and s0 < wall_h[i]:
                s_in[m], s_out[m], z_lo[m], z_hi[m] = s0, s1, boxes[b, 6], boxes[b, 7]
                m += 1
        for c in range(cyls.shape[0]):
            s0, s1 = _circle_interval(px, py, ca, sa, cyls[c])
            if s0 <= s1 and s0 < wall_h[i]:
                s_in[m], s_out[m], z_lo[m], z_hi[m] = s0, s1, cyls[c, 3], cyls[c, 4]
                m += 1
        for k in range(n_el):
            s = wall_h[i]  # horizontal distance of the first hit
            te = tan_e[k]
            if te < 0.0:
                s = min(s, -pz / te)
            elif te > 0.0 and ceiling > pz:
                s = min(s, (ceiling - pz) / te)
            for j in range(m):
                if s_in[j] < s:
                    s = min(s, _z_entry(s_in[j], s_out[j], pz, te, z_lo[j], z_hi[j]))
            out[i * n_el + k] = s / ce[k]
    return out


@numba.njit(cache=True, nogil=True)
def _points(r, noise, noise_std, dirs, range_min, range_max, out):
    """Noisy points along the unit rays ``dirs``; NaN rows outside [range_min, range_max]."""
    for i in range(r.shape[0]):
        ri = r[i] + noise_std * noise[i]
        if math.isfinite(r[i]) and range_min <= ri <= range_max:
            out[i, 0], out[i, 1], out[i, 2] = dirs[i, 0] * ri, dirs[i, 1] * ri, dirs[i, 2] * ri
        else:
            out[i, 0] = out[i, 1] = out[i, 2] = np.nan
    return out


def body_boxes(pose, sections: tuple[BodySection, ...], half_width: float) -> np.ndarray:
    """The chair's body sections at ``pose`` as yawed boxes (S, 8) for the ray caster."""
    x, y, th = (float(v) for v in pose)
    c, s = math.cos(th), math.sin(th)
    rows = []
    for sec in sections:
        mx = 0.5 * (sec.x_min + sec.x_max)
        rows.append((x + c * mx, y + s * mx, c, s, 0.5 * (sec.x_max - sec.x_min), half_width,
                     0.0, sec.z_max))
    return np.asarray(rows, np.float64).reshape(-1, 8)


class HeliosScanner:
    """The simulated 3-D LiDAR. Same interface as the planar scanner (``bind``, ``sensor_pose``,
    ``angles`` of the flattened scan, ``mount``) plus :meth:`cloud`."""

    is_3d = True

    def __init__(self, cfg: HeliosConfig, planar_angles: np.ndarray, robot: Any,
                 sections: tuple[BodySection, ...], person_height: float):
        self.cfg = cfg
        self.robot = robot
        self.mount = (float(robot.lidar_x), float(robot.lidar_y), float(robot.lidar_yaw))
        self.height = float(robot.lidar_z)
        self.angles = np.asarray(planar_angles)  # the flattened scan's bins (the mapper's beams)
        self.azimuths = azimuths(cfg)
        self.elevations = ring_elevations(cfg)
        self.sections = sections
        self.half_width = float(robot.footprint_half_width)
        self.person_height = float(person_height)
        self.lidar_to_base = lidar_to_base_transform(robot)
        ca, sa = np.cos(self.azimuths), np.sin(self.azimuths)
        ce, se = np.cos(self.elevations), np.sin(self.elevations)
        # Unit ray directions in the LiDAR frame, (n_az * n_el, 3), azimuth-major.
        self._dirs = np.stack([np.outer(ca, ce).ravel(), np.outer(sa, ce).ravel(),
                               np.tile(se, len(ca))], axis=1)
        self._seed: tuple[int, ...] | None = None

    def bind(self, grid, objects: tuple[Object3D, ...] = ()) -> None:
        from jaxwheel.maps.raycast_host import HostRaycaster

        self.host = HostRaycaster(grid.occupied_mask(), float(grid.resolution))
        self.grid_origin = tuple(float(v) for v in grid.origin)
        self.boxes, self.cyls = pack_objects(tuple(objects))

    def sensor_pose(self, pose) -> np.ndarray:
        """World (x, y, yaw) of the sensor."""
        from jaxwheel.maps.raycast_host import mounted_pose

        return mounted_pose(pose, self.mount)

    def ranges(self, pose, people_xy=None, people_radii=None) -> np.ndarray:
        """Noise-free 3-D ranges (n_az * n_el,) from the chair at true ``pose`` (inf: no hit)."""
        cfg = self.cfg
        sx, sy, syaw = self.sensor_pose(pose)
        walls = self.host.cast(self.grid_origin, (sx, sy, syaw), self.azimuths, 0.0,
                               cfg.range_max).astype(np.float64)
        walls[walls >= cfg.range_max] = np.inf
        boxes = np.concatenate([self.boxes, body_boxes(pose, self.sections, self.half_width)])
        cyls = self.cyls
        if people_xy is not None and len(people_xy):
            people = np.column_stack([np.asarray(people_xy, float), np.asarray(people_radii, float),
                                      np.zeros(len(people_xy)), np.full(len(people_xy), self.person_height)])
            cyls = np.concatenate([cyls, people])
        out = np.empty(len(self._dirs), np.float64)
        ceiling = np.inf if cfg.ceiling_height is None else float(cfg.ceiling_height)
        return _cast_frame(sx, sy, self.height, syaw, self.azimuths, walls,
                           np.cos(self.elevations), np.tan(self.elevations), boxes, cyls, ceiling,
                           out)

    def cloud(self, base_key, step: int, pose, people_xy=None, people_radii=None,
              t: float = 0.0) -> CloudFrame:
        """The frame at true ``pose``: noisy points (N, 3) float32 in the LiDAR frame, NaN rows
        for rays without a valid return; seeded by (``base_key``, ``step``)."""
        cfg = self.cfg
        r = self.ranges(pose, people_xy, people_radii)
        # One draw per ray, whatever it hits: the same rays get the same noise.
        noise = (self._rng(base_key, step).standard_normal(r.shape, dtype=np.float32)
                 if cfg.noise_std > 0 else np.zeros(r.shape, np.float32))
        points = np.empty((len(r), 3), np.float32)
        _points(r, noise, cfg.noise_std, self._dirs, cfg.range_min, cfg.range_max, points)
        return CloudFrame(points, self.lidar_to_base, float(t), cfg.rings)

    def _rng(self, base_key, step: int) -> np.random.Generator:
        if self._seed is None or self._seed_key is not base_key:
            import jax

            data = np.asarray(jax.random.key_data(base_key)).ravel()
            self._seed, self._seed_key = tuple(int(v) for v in data), base_key
        return np.random.default_rng([*self._seed, int(step), 5515])


# ---------------------------------------------------------------------------- the simulator's
def make_scanner(sim: Any, robot: Any, planar: Any) -> Any:
    """The simulator's LiDAR for ``sim.lidar.model``: the ``planar`` scanner as given, or a
    :class:`HeliosScanner` (its ``to_grid``: the :class:`jaxwheel.maps.cloud.CloudToGrid` that
    turns its clouds into the mapper's scans; ``scan_every``: control periods per frame)."""
    if sim.lidar.model == "planar":
        return planar
    from jaxwheel.errors import ConfigError
    from jaxwheel.maps.cloud import cloud_to_grid
    from jaxwheel.sim.objects3d import body_sections

    cfg = sim.lidar.helios
    every = 1.0 / (cfg.rate_hz * sim.dt)
    if abs(every - round(every)) > 1e-6 or round(every) < 1:
        raise ConfigError(f"sim.lidar.helios.rate_hz: {cfg.rate_hz:g} Hz is not a whole number of "
                          f"control periods (sim.dt {sim.dt:g} s): 1 / (rate_hz dt) = {every:g}")
    sections = body_sections(sim.body.sections, robot)
    scanner = HeliosScanner(cfg, planar.angles, robot, sections, cfg.person_height)
    scanner.scan_every = int(round(every))
    scanner.to_grid = cloud_to_grid(sim, robot, sections)
    # Each row's bin of the flattened scan (the rays' azimuths are fixed; noise is along them).
    scanner.row_bins = scanner.to_grid.bins_of(np.repeat(scanner.azimuths, cfg.rings))
    return scanner


def bind_scanner(scanner: Any, world: Any, objects: tuple[Object3D, ...], robot: Any) -> None:
    """Bind the scanner to the episode's world: the Helios sees the objects in 3-D, the planar
    scan the slice of them its plane (at ``robot.lidar_z``) cuts."""
    if getattr(scanner, "is_3d", False):
        scanner.bind(world, objects)
        return
    if objects:
        from jaxwheel.maps.grid import OccupancyGrid
        from jaxwheel.sim.objects3d import slice_mask

        data = np.array(world.data, copy=True)
        data[slice_mask(objects, float(robot.lidar_z), world.geometry)] = 100
        world = OccupancyGrid(data, world.resolution, world.origin)
    scanner.bind(world)


def with_body(checker: Any, objects: tuple[Object3D, ...], sim: Any, robot: Any) -> Any:
    """The map's collision checker, with the chair's 3-D body against ``objects`` if any."""
    if not objects:
        return checker
    from jaxwheel.sim.objects3d import BodyCollision, CombinedCollision, body_sections

    body = BodyCollision(objects, body_sections(sim.body.sections, robot),
                         robot.footprint_half_width)
    return CombinedCollision(checker, body)
