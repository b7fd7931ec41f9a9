"""Moving people: discs walking waypoint routes, seen through the LiDAR, tracked from scans.

Three parts, used by the simulator's loop (``jaxwheel.sim.episode``) through :class:`Crowd`:

- **Motion** (:class:`Routes`, :func:`route_state`): each person walks a polyline at constant
  speed after a start delay, then stands at its end (or walks it back and forth when ``loop``).
  Positions and velocities are pure functions of time (jnp, jit-able, any batch of times); the
  only randomness is a seeded jitter of speeds and delays drawn once in :func:`make_routes`.
- **Sensing** (:func:`disc_ranges`, :func:`occlude_ranges`): exact ray-vs-disc distances, combined
  with the grid ray caster's ranges by ``min(grid_range, disc_range)``; one jit per shape.
- **Tracking** (:class:`PeopleTracker`, numpy): scan end points not explained by the static map
  are clustered (single linkage), each compact cluster gives a disc (fixed-radius circle fit to
  the visible arc), clusters are associated to tracks by gated nearest neighbour (Hungarian), and
  each track is a constant-velocity Kalman filter. :meth:`PeopleTracker.predictions` gives the
  constant-velocity predictions (K, N+1, 2) and radii (K,) that ``ControlInput.obstacle_centres``
  / ``obstacle_radii`` take.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.sparse.csgraph import connected_components

from jaxwheel.errors import require
from jaxwheel.maps.grid import OccupancyGrid

# --------------------------------------------------------------------------------------------
# Motion


class Routes(NamedTuple):
    """P people as a pytree; routes padded to W waypoints by repeating the last one."""

    waypoints: jnp.ndarray  # (P, W, 2)
    cumlen: jnp.ndarray  # (P, W) arc length at each waypoint
    length: jnp.ndarray  # (P,) route length
    speed: jnp.ndarray  # (P,) m/s
    delay: jnp.ndarray  # (P,) s before starting to walk
    loop: jnp.ndarray  # (P,) bool: walk back and forth
    radius: jnp.ndarray  # (P,) m


def _field(spec: Any, name: str, default: Any) -> Any:
    if isinstance(spec, Mapping):
        return spec.get(name, default)
    return getattr(spec, name, default)


def make_routes(specs: Sequence[Any], seed: int = 0, speed_jitter: float = 0.0,
                delay_jitter_s: float = 0.0) -> Routes:
    """Routes from pedestrian specs (``PedestrianConfig`` or dicts with route/speed/radius/...).

    ``speed_jitter`` scales each speed by U(1 - j, 1 + j) and ``delay_jitter_s`` adds U(0, d) to
    each start delay, drawn from ``np.random.default_rng(seed)`` (so seeds vary the encounters).
    """
    require(len(specs) >= 1, "people", "needs at least one person")
    require(0.0 <= speed_jitter < 1.0, "speed_jitter", f"must be in [0, 1), got {speed_jitter}")
    require(delay_jitter_s >= 0.0, "delay_jitter_s", f"must be >= 0 s, got {delay_jitter_s}")
    rng = np.random.default_rng(seed)
    routes = []
    for i, spec in enumerate(specs):
        pts = np.asarray(_field(spec, "route", []), dtype=float)
        require(pts.ndim == 2 and pts.shape[0] >= 2 and pts.shape[1] == 2, f"people[{i}].route",
                f"needs >= 2 [x, y] waypoints, got {pts.tolist()}")
        require(bool(np.all(np.isfinite(pts))), f"people[{i}].route", "waypoints must be finite")
        routes.append(pts)
    width = max(len(r) for r in routes)
    n = len(routes)
    waypoints = np.zeros((n, width, 2))
    cumlen = np.zeros((n, width))
    for i, pts in enumerate(routes):
        waypoints[i, : len(pts)] = pts
        waypoints[i, len(pts):] = pts[-1]
        seg = np.hypot(*np.diff(waypoints[i], axis=0).T)
        cumlen[i, 1:] = np.cumsum(seg)
    speed = np.array([float(_field(s, "speed", 0.8)) for s in specs])
    radius = np.array([float(_field(s, "radius", 0.25)) for s in specs])
    delay = np.array([float(_field(s, "start_delay_s", 0.0)) for s in specs])
    loop = np.array([bool(_field(s, "loop", False)) for s in specs])
    for i in range(n):
        require(speed[i] > 0, f"people[{i}].speed", f"must be > 0 m/s, got {speed[i]}")
        require(radius[i] > 0, f"people[{i}].radius", f"must be > 0 m, got {radius[i]}")
        require(delay[i] >= 0, f"people[{i}].start_delay_s", f"must be >= 0 s, got {delay[i]}")
    speed = speed * rng.uniform(1.0 - speed_jitter, 1.0 + speed_jitter, n)
    delay = delay + rng.uniform(0.0, delay_jitter_s, n)
    f32 = jnp.float32
    return Routes(
        waypoints=jnp.asarray(waypoints, f32), cumlen=jnp.asarray(cumlen, f32),
        length=jnp.asarray(cumlen[:, -1], f32), speed=jnp.asarray(speed, f32),
        delay=jnp.asarray(delay, f32), loop=jnp.asarray(loop), radius=jnp.asarray(radius, f32),
    )


def _state_one(wp, cum, length, speed, delay, loop, t):
    """Position and velocity of one person at scalar time t."""
    walked = jnp.maximum(t - delay, 0.0) * speed
    safe_len = jnp.maximum(length, 1e-9)
    period = jnp.mod(walked, 2.0 * safe_len)
    back = period > safe_len
    s_loop = jnp.where(back, 2.0 * safe_len - period, period)
    s = jnp.where(loop, s_loop, jnp.minimum(walked, length))
    direction = jnp.where(loop & back, -1.0, 1.0)
    moving = (t > delay) & (loop | (walked < length)) & (length > 0)
    k = jnp.clip(jnp.sum(cum[1:] < s), 0, wp.shape[0] - 2)
    a, b = wp[k], wp[k + 1]
    seg = jnp.maximum(cum[k + 1] - cum[k], 1e-9)
    u = jnp.clip((s - cum[k]) / seg, 0.0, 1.0)
    xy = a + u * (b - a)
    vel = jnp.where(moving, direction * speed * (b - a) / seg, 0.0)
    return xy, vel


@jax.jit
def route_state(routes: Routes, t) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Positions (..., P, 2) and velocities (..., P, 2) of every person at times t (...)."""
    t = jnp.asarray(t, jnp.float32)
    per_person = jax.vmap(_state_one, in_axes=(0, 0, 0, 0, 0, 0, None))
    over_time = per_person
    for _ in range(t.ndim):
        over_time = jax.vmap(over_time, in_axes=(None,) * 6 + (0,))
    return over_time(routes.waypoints, routes.cumlen, routes.length, routes.speed, routes.delay,
                     routes.loop, t)


# --------------------------------------------------------------------------------------------
# Sensing


@jax.jit
def disc_ranges(sensor_pose, angles, centres, radii, range_max) -> jnp.ndarray:
    """Distance along each beam to the first disc it hits; ``range_max`` where it hits none.

    sensor_pose (3,) in the world, angles (B,) in the sensor frame, centres (P, 2), radii (P,).
    A sensor inside a disc reports 0 on every beam (the caller clamps to range_min).
    """
    sensor_pose = jnp.asarray(sensor_pose, jnp.float32)
    theta = sensor_pose[2] + jnp.asarray(angles, jnp.float32)
    d = jnp.stack([jnp.cos(theta), jnp.sin(theta)], axis=-1)  # (B, 2)
    rel = jnp.asarray(centres, jnp.float32) - sensor_pose[:2]  # (P, 2)
    b = d @ rel.T  # (B, P) distance along the beam to the closest approach
    c = jnp.sum(rel**2, axis=-1) - jnp.asarray(radii, jnp.float32) ** 2  # (P,) < 0: inside
    disc = b**2 - c
    root = jnp.sqrt(jnp.maximum(disc, 0.0))
    near = b - root
    hit = (disc >= 0.0) & (near >= 0.0)
    inside = c <= 0.0
    s = jnp.where(inside[None, :], 0.0, jnp.where(hit, near, jnp.inf))
    return jnp.minimum(jnp.min(s, axis=-1), range_max)


def occlude_ranges(ranges, sensor_pose, angles, centres, radii, range_min: float,
                   range_max: float) -> np.ndarray:
    """Grid ranges (B,) with people in front: ``max(range_min, min(grid, disc))``; numpy out."""
    ranges = np.asarray(ranges)
    centres = np.asarray(centres, np.float32).reshape(-1, 2)
    if centres.shape[0] == 0:
        return ranges
    disc = np.asarray(disc_ranges(sensor_pose, angles, centres, np.asarray(radii), range_max))
    return np.maximum(np.minimum(ranges, disc), range_min).astype(ranges.dtype, copy=False)


# --------------------------------------------------------------------------------------------
# Tracking


@dataclass
class TrackerConfig:
    """Tunables of :class:`PeopleTracker` (defaults for people seen by a 0.5 deg LiDAR at 10 Hz)."""

    # A scan point is "static" if an occupied cell of the static map lies within this distance.
    static_tolerance: float = 0.15
    # Points closer than this to each other (single linkage) form one cluster.
    cluster_gap: float = 0.3
    min_points: int = 3  # fewer points: noise
    max_extent: float = 1.2  # m; longer clusters are walls the static map does not know yet
    radius_min: float = 0.15  # m; the disc fitted to a cluster
    radius_max: float = 0.5
    radius_margin: float = 0.05  # added to the fitted radius in predictions
    max_range: float = 8.0  # m; farther points are ignored (sparse, irrelevant to the MPC)
    gate: float = 1.0  # m; association radius around a track's predicted position
    meas_std: float = 0.05  # m, measurement noise of a cluster centre
    accel_std: float = 1.0  # m/s^2, white-noise acceleration of a walking person
    init_speed_std: float = 1.0  # m/s, velocity prior of a new track
    min_hits: int = 3  # updates before a track is reported
    # A map built from the same scans (the chair's mapper) marks a person's cells occupied at
    # once; only cells occupied for this long count as static background. A person standing
    # still longer becomes background (the MPC still avoids them through the map).
    static_age_s: float = 2.0
    max_missed_s: float = 1.0  # drop a track not seen for this long
    max_tracks: int = 16

    def __post_init__(self) -> None:
        for name in ("static_tolerance", "cluster_gap", "max_extent", "radius_min", "gate",
                     "meas_std", "accel_std", "init_speed_std", "max_missed_s", "max_range",
                     "static_age_s"):
            value = getattr(self, name)
            require(math.isfinite(value) and value > 0, name, f"must be > 0, got {value}")
        require(self.radius_max >= self.radius_min, "radius_max",
                f"must be >= radius_min, got {self.radius_max} < {self.radius_min}")
        require(self.radius_margin >= 0, "radius_margin", f"must be >= 0, got {self.radius_margin}")
        require(self.min_points >= 1, "min_points", f"must be >= 1, got {self.min_points}")
        require(self.min_hits >= 1, "min_hits", f"must be >= 1, got {self.min_hits}")
        require(self.max_tracks >= 1, "max_tracks", f"must be >= 1, got {self.max_tracks}")


@dataclass
class Track:
    """A constant-velocity Kalman track: state (x, y, vx, vy), covariance (4, 4)."""

    track_id: int
    state: np.ndarray
    cov: np.ndarray
    t: float  # time of the state
    radius: float
    hits: int = 1
    last_seen: float = 0.0

    @property
    def position(self) -> np.ndarray:
        return self.state[:2]

    @property
    def velocity(self) -> np.ndarray:
        return self.state[2:]


def _cv_matrices(dt: float, accel_std: float) -> tuple[np.ndarray, np.ndarray]:
    f = np.eye(4)
    f[0, 2] = f[1, 3] = dt
    q1 = accel_std**2 * np.array([[dt**4 / 4, dt**3 / 2], [dt**3 / 2, dt**2]])
    q = np.zeros((4, 4))
    q[np.ix_([0, 2], [0, 2])] = q1
    q[np.ix_([1, 3], [1, 3])] = q1
    return f, q


def static_mask(points: np.ndarray, grid: OccupancyGrid, tolerance: float,
                occupied: np.ndarray | None = None) -> np.ndarray:
    """True for points within ``tolerance`` of an occupied cell of ``grid`` (numpy, vectorised);
    ``occupied`` (H, W) overrides which cells count (default: occupancy >= 50)."""
    points = np.asarray(points, float).reshape(-1, 2)
    if points.shape[0] == 0:
        return np.zeros(0, bool)
    occ = grid.occupied_mask(50) if occupied is None else occupied
    geom = grid.geometry
    n = int(math.ceil(tolerance / geom.resolution))
    rc = geom.world_to_cell(points)  # (N, 2)
    offs = np.arange(-n, n + 1)
    dr, dc = np.meshgrid(offs, offs, indexing="ij")
    keep = np.hypot(dr, dc) * geom.resolution <= tolerance + geom.resolution
    dr, dc = dr[keep], dc[keep]
    rows = rc[:, 0:1] + dr[None, :]
    cols = rc[:, 1:2] + dc[None, :]
    inside = (rows >= 0) & (rows < occ.shape[0]) & (cols >= 0) & (cols < occ.shape[1])
    hit = np.zeros(rows.shape, bool)
    hit[inside] = occ[rows[inside], cols[inside]]
    return hit.any(axis=1)


def cluster_points(points: np.ndarray, gap: float) -> list[np.ndarray]:
    """Single-linkage clusters of points (N, 2) with link distance ``gap``; index arrays."""
    points = np.asarray(points, float).reshape(-1, 2)
    if points.shape[0] == 0:
        return []
    d = np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))
    n, labels = connected_components(d <= gap, directed=False)
    return [np.flatnonzero(labels == k) for k in range(n)]


def fit_disc(points: np.ndarray, sensor_xy: np.ndarray, radius_min: float, radius_max: float,
             iterations: int = 8) -> tuple[np.ndarray, float]:
    """Centre and radius of a disc from the arc of its surface a sensor sees.

    Radius = half the arc's extent (clipped); the centre starts behind the centroid (away from the
    sensor) and is refined by Gauss-Newton on sum (|p - c| - r)^2 with r fixed.
    """
    points = np.asarray(points, float)
    extent = float(np.max(np.hypot(*(points[:, None] - points[None]).transpose(2, 0, 1))))
    r = float(np.clip(extent / 2.0, radius_min, radius_max))
    centroid = points.mean(axis=0)
    view = centroid - np.asarray(sensor_xy, float)
    view /= max(np.linalg.norm(view), 1e-9)
    c = centroid + view * (2.0 / math.pi) * r
    for _ in range(iterations):
        diff = c - points
        dist = np.maximum(np.linalg.norm(diff, axis=1), 1e-9)
        res = dist - r
        jac = diff / dist[:, None]
        step, *_ = np.linalg.lstsq(jac, -res, rcond=None)
        c = c + step
        if np.linalg.norm(step) < 1e-5:
            break
    # Keep the centre on the far side of the arc (an ill-conditioned fit can flip it).
    if np.dot(c - centroid, view) < 0:
        c = centroid + view * (2.0 / math.pi) * r
    return c, r


@dataclass
class PeopleTracker:
    """Tracks moving discs from LiDAR scans; see the module docstring."""

    cfg: TrackerConfig = field(default_factory=TrackerConfig)
    tracks: list[Track] = field(default_factory=list)
    _next_id: int = 0
    _occupied_since: np.ndarray | None = None  # per map cell: time it became occupied (inf: not)
    _map_key: tuple | None = None

    def reset(self) -> None:
        self.tracks = []
        self._next_id = 0
        self._occupied_since = None
        self._map_key = None

    def background(self, t: float, static_map: OccupancyGrid) -> np.ndarray:
        """Cells of ``static_map`` occupied for at least ``static_age_s`` (see TrackerConfig).

        Cells already occupied when a map (shape, origin) is first seen count as old."""
        occ = static_map.occupied_mask(50)
        key = (occ.shape, tuple(static_map.origin), float(static_map.resolution))
        if self._map_key != key:
            self._map_key = key
            self._occupied_since = np.where(occ, -np.inf, np.inf)
        since = np.where(occ, np.minimum(self._occupied_since, t), np.inf)
        self._occupied_since = since
        return occ & (t - since >= self.cfg.static_age_s)

    def detect(self, points: np.ndarray, sensor_xy: np.ndarray) -> list[tuple[np.ndarray, float]]:
        """Discs (centre, radius) from dynamic points (N, 2): compact clusters only."""
        cfg = self.cfg
        points = np.asarray(points, float).reshape(-1, 2)
        if points.shape[0] == 0:
            return []
        near = np.hypot(*(points - sensor_xy).T) <= cfg.max_range
        points = points[near]
        out = []
        for idx in cluster_points(points, cfg.cluster_gap):
            if idx.size < cfg.min_points:
                continue
            pts = points[idx]
            extent = float(np.max(np.hypot(*(pts[:, None] - pts[None]).transpose(2, 0, 1))))
            if extent > cfg.max_extent:
                continue
            out.append(fit_disc(pts, sensor_xy, cfg.radius_min, cfg.radius_max))
        return out

    def _predict_to(self, track: Track, t: float) -> tuple[np.ndarray, np.ndarray]:
        f, q = _cv_matrices(max(t - track.t, 0.0), self.cfg.accel_std)
        return f @ track.state, f @ track.cov @ f.T + q

    def update(self, t: float, points: np.ndarray, sensor_xy) -> list[Track]:
        """One scan's dynamic points (N, 2) in the world at time t; returns confirmed tracks."""
        cfg = self.cfg
        sensor_xy = np.asarray(sensor_xy, float)[:2]
        detections = self.detect(points, sensor_xy)
        predicted = [self._predict_to(tr, t) for tr in self.tracks]
        assigned_det: set[int] = set()
        if self.tracks and detections:
            cost = np.array([[np.linalg.norm(x[:2] - c) for c, _ in detections]
                             for x, _ in predicted])
            big = 1e6
            rows, cols = linear_sum_assignment(np.where(cost <= cfg.gate, cost, big))
            h = np.zeros((2, 4))
            h[0, 0] = h[1, 1] = 1.0
            r_meas = np.eye(2) * cfg.meas_std**2
            for i, j in zip(rows, cols, strict=True):
                if cost[i, j] > cfg.gate:
                    continue
                x, p = predicted[i]
                centre, radius = detections[j]
                s = h @ p @ h.T + r_meas
                k = p @ h.T @ np.linalg.inv(s)
                tr = self.tracks[i]
                tr.state = x + k @ (centre - h @ x)
                tr.cov = (np.eye(4) - k @ h) @ p
                tr.t = t
                tr.last_seen = t
                tr.hits += 1
                tr.radius = 0.8 * tr.radius + 0.2 * radius
                assigned_det.add(j)
        for j, (centre, radius) in enumerate(detections):
            if j in assigned_det or len(self.tracks) >= cfg.max_tracks:
                continue
            cov = np.diag([cfg.meas_std**2] * 2 + [cfg.init_speed_std**2] * 2)
            self.tracks.append(Track(self._next_id, np.r_[centre, 0.0, 0.0], cov, t, radius,
                                     hits=1, last_seen=t))
            self._next_id += 1
        self.tracks = [tr for tr in self.tracks if t - tr.last_seen <= cfg.max_missed_s]
        return self.confirmed()

    def update_from_scan(self, t: float, ranges, angles, sensor_pose, static_map: OccupancyGrid,
                         range_min: float, range_max: float) -> list[Track]:
        """Track from a LaserScan-like scan: ranges (B,), sensor-frame angles (B,), pose (3,)."""
        ranges = np.asarray(ranges, float)
        x, y, th = (float(v) for v in sensor_pose)
        valid = np.isfinite(ranges) & (ranges > range_min) & (ranges < range_max)
        a = th + np.asarray(angles, float)[valid]
        pts = np.stack([x + ranges[valid] * np.cos(a), y + ranges[valid] * np.sin(a)], -1)
        background = self.background(float(t), static_map)
        dynamic = pts[~static_mask(pts, static_map, self.cfg.static_tolerance, background)]
        return self.update(t, dynamic, (x, y))

    def confirmed(self) -> list[Track]:
        return [tr for tr in self.tracks if tr.hits >= self.cfg.min_hits]

    def predictions(self, t: float, n_steps: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Constant-velocity predictions of confirmed tracks: centres (K, N+1, 2), radii (K,).

        Row 0 is the position at time t, row k at t + k dt. K = 0 gives arrays of shape (0, N+1, 2)
        and (0,).
        """
        tracks = self.confirmed()
        steps = np.arange(n_steps + 1) * dt
        centres = np.zeros((len(tracks), n_steps + 1, 2))
        radii = np.zeros(len(tracks))
        for i, tr in enumerate(tracks):
            x, _ = self._predict_to(tr, t)
            centres[i] = x[None, :2] + steps[:, None] * x[None, 2:]
            radii[i] = tr.radius + self.cfg.radius_margin
        return centres, radii


# --------------------------------------------------------------------------------------------
# What the simulator holds


class Crowd:
    """The people of one episode: true motion, their effect on scans, and the chair's tracker.

    ``tracking`` = "lidar" (predictions from :class:`PeopleTracker`) or "oracle" (the true
    positions and velocities, for ablations). The tracker is fed either explicitly with
    :meth:`observe` (the scan, the chair's estimated sensor pose and its map) or, when the loop
    only calls :meth:`occlude_scan` then :meth:`tracked_predictions`, with the returns the people
    caused in the last occluded scan (background subtraction against the true map, true pose). By default each seed scales the
    configured speeds by U(0.9, 1.1) and adds U(0, 1) s to the start delays, so seeds vary the
    encounters; pass ``speed_jitter=0, delay_jitter_s=0`` for the exact configured motion.
    """

    def __init__(self, specs: Sequence[Any], seed: int = 0, speed_jitter: float = 0.1,
                 delay_jitter_s: float = 1.0, tracking: str = "lidar",
                 tracker: TrackerConfig | None = None, prediction_dt: float = 0.1):
        require(tracking in ("lidar", "oracle"), "tracking",
                f"must be 'lidar' or 'oracle', got {tracking!r}")
        self.routes = make_routes(specs, seed, speed_jitter, delay_jitter_s)
        self.radii = np.asarray(self.routes.radius, float)
        self.tracking = tracking
        self.tracker = PeopleTracker(tracker or TrackerConfig())
        self.prediction_dt = float(prediction_dt)
        self._t_last = -math.inf
        self._pending: tuple[np.ndarray, tuple[float, float]] | None = None

    def __len__(self) -> int:
        return int(self.radii.shape[0])

    def state(self, t) -> tuple[np.ndarray, np.ndarray]:
        xy, vel = route_state(self.routes, t)
        return np.asarray(xy, float), np.asarray(vel, float)

    def positions(self, t) -> np.ndarray:
        """(P, 2) true centres at time t (or (T, P, 2) for times (T,))."""
        return self.state(t)[0]

    def occlude_scan(self, ranges, angles, sensor_pose, people_xy=None, range_max: float = 20.0,
                     range_min: float = 0.0, t: float | None = None) -> np.ndarray:
        """Grid ranges with the people (at ``people_xy``, or at time ``t``) in front.

        Also keeps the scan's returns from people (beams the discs shortened: the points the
        *true* static map does not explain) for the tracker, used by the next
        :meth:`tracked_predictions` unless :meth:`observe` is called for this scan.
        """
        if people_xy is None:
            people_xy = self.positions(0.0 if t is None else t)
        grid_ranges = np.asarray(ranges)
        out = occlude_ranges(grid_ranges, sensor_pose, angles, people_xy, self.radii, range_min,
                             range_max)
        x, y, th = (float(v) for v in sensor_pose)
        hit = (out < grid_ranges) & (out < range_max) & (out > range_min)
        a = th + np.asarray(angles, float)[hit]
        r = out[hit].astype(float)
        self._pending = (np.stack([x + r * np.cos(a), y + r * np.sin(a)], -1), (x, y))
        return out

    def observe(self, t: float, ranges, angles, sensor_pose, static_map: OccupancyGrid,
                range_min: float = 0.1, range_max: float = 20.0) -> None:
        """Feed one scan as the chair sees it (estimated sensor pose, its own static map: points
        near occupied cells of ``static_map`` are background) to the tracker."""
        self._pending = None
        self._t_last = float(t)
        if self.tracking == "lidar":
            self.tracker.update_from_scan(t, ranges, angles, sensor_pose, static_map, range_min,
                                          range_max)

    def tracked_predictions(self, t: float, n_steps: int, dt: float | None = None
                            ) -> tuple[np.ndarray, np.ndarray]:
        """Predicted centres (K, N+1, 2) and radii (K,) for ControlInput (see the class doc)."""
        dt = self.prediction_dt if dt is None else float(dt)
        if self._pending is not None and self.tracking == "lidar" and t > self._t_last:
            points, sensor_xy = self._pending
            self.tracker.update(t, points, sensor_xy)
            self._t_last = float(t)
        self._pending = None
        if self.tracking == "oracle":
            xy, vel = self.state(t)
            steps = np.arange(n_steps + 1) * dt
            return xy[:, None, :] + steps[None, :, None] * vel[:, None, :], self.radii.copy()
        return self.tracker.predictions(t, n_steps, dt)
