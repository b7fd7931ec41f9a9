"""The closed loop: true world -> LiDAR -> mapper -> A* -> MPC -> chair, with outcome rules.

:class:`Navigator` owns everything that should be built (and compiled) once: the controller, the
chair step, the scan and mapper functions. ``Navigator.run(...)`` runs one episode on a true
:class:`~jaxwheel.maps.grid.OccupancyGrid` and returns its :class:`EpisodeRecord` (with
``record.summary``); :func:`run_episode` is the one-call convenience.

Per control step (period ``sim.dt``) the stages of :mod:`jaxwheel.sim.stages` run on an
``EpisodeState``: outcome checks on the *true* pose (collision: exact rectangle vs cells,
people; goal reached, then the next goal of the sequence; timeout), the LiDAR scan of the true
map, mapping at the *estimated* pose (``sim.map_known=false``) and the local SDF, A* replanning
(``ReplanPolicy``), the controller, the give-up rules (skip the goal or stop safely) and the
chair's physics for one period (lag, limits, disturbances, odometry).
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Any

import jax
import numpy as np

from jaxwheel.control.interface import LocalController
from jaxwheel.errors import ConfigError
from jaxwheel.maps.grid import OccupancyGrid
from jaxwheel.robot import WheelchairParams, footprint_corners, inscribed_radius
from jaxwheel.sim.chair import chair_params, chair_step, initial_state
from jaxwheel.sim.collision import CollisionChecker, chassis_rectangle
from jaxwheel.sim.comfort import record_comfort
from jaxwheel.sim.config import GoalToleranceConfig, SimConfig
from jaxwheel.sim.endpoints import free_goals, start_clearance_note
from jaxwheel.sim.goals import GoalSequence
from jaxwheel.sim.local_map import crop_window, local_sdf, window_size_cells
from jaxwheel.sim.record import (
    EpisodeLog,
    EpisodeRecord,
    EpisodeSummary,
    LoopTiming,
    ScanRecord,
)
from jaxwheel.sim.stages import EpisodeLoop, EpisodeSetup, EpisodeState


def validate_episode(
    grid: OccupancyGrid, start: np.ndarray, goals: np.ndarray, checker: CollisionChecker
) -> None:
    """Bad input -> ConfigError naming the pose: NaN, off the map, start in collision."""
    start = np.asarray(start, dtype=float)
    goals = np.asarray(goals, dtype=float).reshape(-1, 3)
    if start.shape != (3,) or not np.all(np.isfinite(start)):
        raise ConfigError(f"start: must be a finite [x, y, theta], got {start.tolist()}")
    if goals.shape[0] == 0:
        raise ConfigError("goal: no goal given")
    for i, g in enumerate(goals):
        if not np.all(np.isfinite(g)):
            raise ConfigError(f"goal[{i}]: must be a finite [x, y, theta], got {g.tolist()}")
    geom = grid.geometry
    x0, x1, y0, y1 = geom.extent
    if not geom.in_bounds(geom.world_to_cell(start[:2])):
        raise ConfigError(
            f"start: ({start[0]:g}, {start[1]:g}) is off the map "
            f"(x in [{x0:g}, {x1:g}], y in [{y0:g}, {y1:g}])"
        )
    for i, g in enumerate(goals):
        if not geom.in_bounds(geom.world_to_cell(g[:2])):
            raise ConfigError(
                f"goal[{i}]: ({g[0]:g}, {g[1]:g}) is off the map "
                f"(x in [{x0:g}, {x1:g}], y in [{y0:g}, {y1:g}])"
            )
    collides, _ = checker.check(start)
    if collides:
        raise ConfigError(
            f"start: pose ({start[0]:g}, {start[1]:g}, {start[2]:g}) puts the footprint "
            f"on an occupied cell of the map ({start_clearance_note(start, checker, grid, checker.window_m)})"
        )


def _bucket(n: int, b: int) -> int:
    return int(math.ceil(n / b) * b)


def pad_grid(grid: OccupancyGrid, bucket: int) -> OccupancyGrid:
    """Pad the map at its top/right with unknown cells to a multiple of ``bucket`` cells.

    Maps of similar size then share compiled scan/mapper functions. Unknown cells are not
    obstacles for collisions (an unknown area beyond a wall is unreachable anyway).
    """
    h, w = grid.shape
    hb, wb = _bucket(h, bucket), _bucket(w, bucket)
    if (hb, wb) == (h, w):
        return grid
    data = np.full((hb, wb), -1, dtype=np.int8)
    data[:h, :w] = grid.data
    return OccupancyGrid(data, grid.resolution, grid.origin)


# Compiled functions shared by every Navigator in the process (keyed by their static numbers).
_SCAN_FNS: dict[tuple, Any] = {}
_PHYSICS_FNS: dict[tuple, Any] = {}
_NOISE_FNS: dict[int, Any] = {}
# Steps of range noise drawn per call (720 beams x 128 steps: ~1 ms, so ~8 us a step).
_NOISE_CHUNK = 128


class _Scanner:
    """Simulated LiDAR on the true map: ray casting + range noise in one jitted call."""

    def __init__(self, sim: SimConfig, robot: WheelchairParams):
        from jaxwheel.maps import lidar

        self._lidar = lidar
        self.cfg = sim.lidar
        # The mount comes from the robot group (it changes with robot=jackal).
        self.mount = (float(robot.lidar_x), float(robot.lidar_y), float(robot.lidar_yaw))
        self.angles = np.asarray(lidar.beam_angles(self.cfg))

    def bind(self, grid: OccupancyGrid) -> None:
        import jax.numpy as jnp

        res = float(grid.resolution)
        cfg = self.cfg
        self._noise = None
        if cfg.backend == "numba":
            from jaxwheel.maps.raycast_host import HostRaycaster

            self.host = HostRaycaster(grid.occupied_mask(), res)
            self.grid_origin = tuple(float(v) for v in grid.origin)
            n_beams = cfg.n_beams
            if n_beams not in _NOISE_FNS:

                def noise(base_key, steps):  # each step's draw is fold_in(key, step)'s
                    return jax.vmap(lambda s: jax.random.normal(
                        jax.random.fold_in(base_key, s), (n_beams,), jnp.float32))(steps)

                _NOISE_FNS[n_beams] = jax.jit(noise)
            self._noise_fn = _NOISE_FNS[n_beams]
            return
        self.host = None
        # The true map is static: its distance field is built once per episode (fast raycast).
        self.occ = self._lidar.prepare_raycast(grid.occupied_mask(), res)
        self.origin = jnp.asarray(grid.origin, jnp.float32)
        key = (res, cfg.n_beams, cfg.fov_deg, cfg.angle_min_deg, cfg.range_min, cfg.range_max,
               cfg.noise_std)
        if key not in _SCAN_FNS:
            lidar = self._lidar
            angles = jnp.asarray(self.angles)

            def scan(base_key, step, occ, origin, sensor_pose):
                key = jax.random.fold_in(base_key, step)
                r = lidar.raycast_prepared(occ, origin, sensor_pose, angles, cfg.range_min,
                                           cfg.range_max)
                if cfg.noise_std > 0:
                    r = lidar.add_range_noise(key, r, cfg.noise_std, cfg.range_min, cfg.range_max)
                return r

            _SCAN_FNS[key] = jax.jit(scan)
        self._scan = _SCAN_FNS[key]

    def sensor_pose(self, pose) -> np.ndarray:
        """World pose of the sensor (numpy; same composition as jaxwheel.maps.lidar.lidar_pose)."""
        from jaxwheel.maps.raycast_host import mounted_pose

        return mounted_pose(pose, self.mount)

    def scan(self, base_key, step: int, sensor_pose) -> np.ndarray:
        if self.host is None:
            return np.asarray(self._scan(base_key, step, self.occ, self.origin,
                                         np.asarray(sensor_pose, np.float32)))
        cfg = self.cfg
        # The pose as float32, as the JAX scan gets it (the same rays up to rounding).
        pose = np.asarray(sensor_pose, np.float32).astype(np.float64)
        r = self.host.cast(self.grid_origin, pose, self.angles, cfg.range_min, cfg.range_max)
        if cfg.noise_std <= 0:
            return r
        n = self._noise_chunk(base_key, step)
        noisy = np.clip(r + np.float32(cfg.noise_std) * n, cfg.range_min, cfg.range_max)
        return np.where(r >= cfg.range_max, np.float32(cfg.range_max), noisy).astype(np.float32)

    def _noise_chunk(self, base_key, step: int) -> np.ndarray:
        """The range noise of ``step``: drawn _NOISE_CHUNK steps at a time in one jitted call."""
        first = step - step % _NOISE_CHUNK
        cached = self._noise
        if cached is None or cached[0] is not base_key or cached[1] != first:
            steps = np.arange(first, first + _NOISE_CHUNK, dtype=np.uint32)
            self._noise = (base_key, first, np.asarray(self._noise_fn(base_key, steps)))
        return self._noise[2][step - first]


class _KnownMap:
    """The planner's and MPC's map: the true map (map_known) or the mapper's estimate.

    Mapping runs on a fixed-size window around the sensor (the mapper's reach) so a scan costs
    the same on any map and compiles once per resolution; on maps smaller than that window
    the whole map is updated instead.
    """

    def __init__(self, sim: SimConfig):
        self.sim = sim

    def reset(self, true_grid: OccupancyGrid, angles: np.ndarray) -> None:
        from jaxwheel.maps.mapper import mapper_init

        self.true_grid = true_grid
        self.angles = np.asarray(angles, np.float32)
        if self.sim.map_known:
            self.data = true_grid.data
            return
        h, w = true_grid.shape
        res = float(true_grid.resolution)
        reach = min(self.sim.mapper.max_range, self.sim.lidar.range_max)
        half = int(math.ceil(reach / res)) + 2
        self.full = (2 * half) ** 2 >= h * w
        self.window = (h, w) if self.full else (2 * half, 2 * half)
        self.prior = float(np.asarray(mapper_init((1, 1), self.sim.mapper).log_odds)[0, 0])
        self.log_odds = np.full((h, w), self.prior, np.float32)
        self.data = np.full((h, w), -1, np.int8)
        self.inserter = None
        if self.sim.mapper.backend == "numba":
            from jaxwheel.maps.scan_insertion import ScanInserter

            self.inserter = ScanInserter(true_grid.geometry, self.sim.mapper, self.angles,
                                         self.sim.lidar.range_min, self.sim.lidar.range_max)

    def update(self, ranges: np.ndarray, sensor_pose: np.ndarray) -> None:
        if self.sim.map_known:
            return
        if self.inserter is not None:  # in place on the whole map: only touched cells change
            self.inserter.insert(self.log_odds, self.data, sensor_pose, ranges)
            return
        from jaxwheel.maps.grid import GridGeometry
        from jaxwheel.maps.mapper import MapperState, mapper_to_grid, mapper_update

        grid = self.true_grid
        h, w = grid.shape
        wh, ww = self.window
        if self.full:
            r0 = c0 = 0
        else:
            rc = grid.geometry.world_to_cell(np.asarray(sensor_pose[:2], float))
            r0, c0 = int(rc[0]) - wh // 2, int(rc[1]) - ww // 2
        rs, re, cs, ce = max(r0, 0), min(r0 + wh, h), max(c0, 0), min(c0 + ww, w)
        if rs >= re or cs >= ce:
            return
        crop = np.full((wh, ww), self.prior, np.float32)
        crop[rs - r0 : re - r0, cs - c0 : ce - c0] = self.log_odds[rs:re, cs:ce]
        res = float(grid.resolution)
        ox, oy, yaw = grid.origin
        c, s = math.cos(yaw), math.sin(yaw)
        geom = GridGeometry(res, (ox + c * c0 * res - s * r0 * res, oy + s * c0 * res + c * r0 * res, yaw),
                            (wh, ww))
        state = mapper_update(MapperState(crop), sensor_pose, self.angles, ranges, geom, self.sim.mapper,
                              self.sim.lidar.range_min, self.sim.lidar.range_max)
        window_grid = mapper_to_grid(state, geom, self.sim.mapper)
        lo = np.asarray(state.log_odds)
        self.log_odds[rs:re, cs:ce] = lo[rs - r0 : re - r0, cs - c0 : ce - c0]
        self.data[rs:re, cs:ce] = window_grid.data[rs - r0 : re - r0, cs - c0 : ce - c0]

    @property
    def grid(self) -> OccupancyGrid:
        g = self.true_grid
        return OccupancyGrid(self.data, g.resolution, g.origin)


class Navigator:
    """Build once, run many episodes (compiled functions are shared across episodes)."""

    def __init__(
        self,
        robot: WheelchairParams,
        sim: SimConfig,
        planner_cfg: Any,
        controller_cfg: Any = None,
        controller: LocalController | None = None,
    ):
        self.robot = robot
        self.sim = sim
        self.planner_cfg = planner_cfg
        if controller is None:
            from jaxwheel.control import make_controller

            controller = make_controller(controller_cfg, robot, dt=sim.dt)
        self.controller = controller
        self.controller_name = str(getattr(controller, "name", getattr(controller_cfg, "name", "?")))
        from jaxwheel.sim.helios import make_scanner

        self.scanner = make_scanner(sim, robot, _Scanner(sim, robot))
        self._objects: tuple = ()
        self.known = _KnownMap(sim)
        self.rect = chassis_rectangle(robot)
        self.inscribed = float(inscribed_radius(robot))
        self.localizer = _make_localizer(sim, robot)

    def _physics(self, checker: CollisionChecker):
        """The chair's dynamics (one jitted call per control step), then the exact collision
        test of the new pose (numba: ~6 us, where the jitted window test took ~0.5 ms)."""
        sim = self.sim
        dt, sub, loc = sim.dt, sim.chair.substeps, sim.chair.localization
        key = (dt, sub, loc)
        if key not in _PHYSICS_FNS:

            def dynamics(params, state, command, base_key, step):
                k = jax.random.fold_in(base_key, step)
                return chair_step(params, state, command, k, dt, sub, loc)

            _PHYSICS_FNS[key] = jax.jit(dynamics)
        dynamics = _PHYSICS_FNS[key]

        def physics(params, state, command, base_key, step):
            state, info = dynamics(params, state, command, base_key, step)
            collides, clearance = checker.check(np.asarray(state.pose))
            return state, info, collides, clearance

        return physics

    # ------------------------------------------------------------------ planning
    def _plan(self, grid: OccupancyGrid, pose: np.ndarray, goal: np.ndarray,
              approach_committed: bool = False):
        from jaxwheel.maps.costmap import inflate_costmap
        from jaxwheel.planning import NoPathError, plan

        costmap = inflate_costmap(grid, self.robot, self.planner_cfg.costmap)
        try:
            # With the robot, plan() adds the heading-aware final approach where turning in
            # place at the goal is not collision-free (jaxwheel.planning.approach).
            return plan(costmap, pose, goal, self.planner_cfg, robot=self.robot,
                        approach_committed=approach_committed,
                        unknown=np.asarray(grid.data) < 0), ""
        except NoPathError as exc:
            # The exception itself: a PassageTooNarrowError is a verdict the loop acts on.
            return None, exc

    # ------------------------------------------------------------------ episode
    def run(
        self,
        grid: OccupancyGrid,
        start,
        goals,
        *,
        name: str = "episode",
        seed: int = 0,
        map_path: str = "",
        goal_tolerance: GoalToleranceConfig | None = None,
        time_limit_s: float | None = None,
        disturbances: list | None = None,
        people: list | None = None,
        keep_scans: bool = True,
        objects3d: Any = None,
    ) -> EpisodeRecord:
        """One episode on the true map ``grid`` from ``start`` through ``goals`` (the stages of
        each control period: :mod:`jaxwheel.sim.stages`); the record, with ``record.summary``."""
        wall0 = time.perf_counter()
        cpu0 = time.process_time()
        sim = self.sim
        start = np.asarray(start, dtype=float).reshape(3)
        goals = np.asarray(goals, dtype=float).reshape(-1, 3)
        world = pad_grid(grid, sim.shape_bucket)
        # Cells added by padding count as map border for collisions.
        checker = CollisionChecker(world, self.robot, sim.clearance_window_m)
        # 3-D objects beyond the map (issue 20): the chair's 3-D body is checked against them.
        from jaxwheel.sim.helios import with_body
        from jaxwheel.sim.objects3d import parse_objects3d

        self._objects = parse_objects3d(objects3d, f"{name}: ")
        checker = with_body(checker, self._objects, sim, self.robot)
        self.collision = checker
        validate_episode(grid, start, goals, checker)
        # A goal in collision is an input error unless nearest_free moves it (then an event).
        planner = self.planner_cfg
        goals, goal_notes = free_goals(goals, checker, grid, self.robot, planner.start_goal_policy,
                                       planner.nearest_free_radius_m, sim.moved_goal_clearance_m)
        start = self._perturbed_start(start, seed, checker)
        setup = self._setup(world, checker, seed, wall0, cpu0, goal_tolerance, time_limit_s,
                            disturbances, people, keep_scans)
        log = EpisodeLog(events=[(0.0, note) for note in goal_notes])
        if self.localizer is not None:
            self.localizer.reset(start, seed)
        loop = EpisodeLoop(self, setup, log)
        collides, clearance = checker.check(start)
        state = EpisodeState(chair=initial_state(start), goals=GoalSequence.start(goals, 0.0, start),
                             pose_est=start.copy(), collides=collides, clearance=clearance)
        loop.path_changed(state)  # the first goal: no path yet
        self._drive(loop, state, grid, log)

        wall = time.perf_counter() - wall0
        steady = wall - state.first_step_wall_s
        steady_cpu = time.process_time() - cpu0 - state.first_step_cpu_s
        timing = LoopTiming(wall, state.first_step_wall_s, steady, steady_cpu,
                            loop.clock.per_step_ms(steady, state.step - 1))
        # (state.goals.goals: the sequence with any goal received over ROS 2 added)
        record = self._make_record(name, seed, start, state.goals.goals, log, grid, setup.crowd)
        record.summary = EpisodeSummary.from_record(
            record, outcome=state.outcome, message=state.message, min_clearance_m=state.min_clear,
            goals_skipped=state.goals.skipped, replans=state.replans, timing=timing,
            map_path=map_path, comfort=record_comfort(record, self.robot, sim.comfort),
            localization=self._localization_summary(record))
        return record

    def _drive(self, loop: EpisodeLoop, state: EpisodeState, grid: OccupancyGrid,
               log: EpisodeLog) -> None:
        """The periods until the episode ends; with ``sim.ros2.enabled`` each one published
        and paced, and goals taken from /goal_pose (jaxwheel.sim.ros2_session)."""
        session = None
        if self.sim.ros2.enabled:
            from jaxwheel.sim.ros2_session import SimRos2Session

            session = SimRos2Session(self.sim.ros2, self, grid, log)
        try:
            while state.outcome is None:
                loop.step(state)
                if session is not None:
                    session.after_step(state, loop)
        finally:
            if session is not None:
                session.close()

    def _setup(self, world: OccupancyGrid, checker: CollisionChecker, seed: int, wall0: float,
               cpu0: float, goal_tolerance, time_limit_s, disturbances, people,
               keep_scans: bool) -> EpisodeSetup:
        """Bind the scanner and the known map to the world; the episode's constants and keys."""
        sim = self.sim
        from jaxwheel.sim.helios import bind_scanner

        bind_scanner(self.scanner, world, self._objects, self.robot)
        self.known.reset(world, self.scanner.angles)
        people_cfg = sim.people if people is None else people
        crowd = None
        if people_cfg:
            from jaxwheel.sim.people import Crowd

            crowd = Crowd(people_cfg, seed=seed)
        self.controller.reset()
        self._sdf_cache = None
        disturbances = sim.disturbances if disturbances is None else disturbances
        chair_key, scan_key = jax.random.split(jax.random.PRNGKey(seed))
        return EpisodeSetup(
            tol=goal_tolerance or sim.goal_tolerance,
            time_limit_s=float(time_limit_s or sim.time_limit_s),
            crowd=crowd,
            params=chair_params(self.robot, sim.chair, disturbances),
            physics=self._physics(checker),
            chair_key=chair_key,
            scan_key=scan_key,
            window_cells=window_size_cells(sim.local_window_m, float(world.resolution)),
            keep_scans=keep_scans,
            wall0=wall0,
            cpu0=cpu0,
        )

    def _local_sdf(self, known: OccupancyGrid, pose: np.ndarray, win: int):
        """The window SDF, recomputed only when the chair nears the window's edge or the window's
        obstacles changed (unknown <-> free changes do not move the SDF)."""
        cache = self._sdf_cache
        if cache is not None:
            sdf, values, window, centre = cache
            near_edge = np.hypot(*(pose[:2] - centre)) > self.sim.sdf_recentre_m
            if not near_edge:
                current = crop_window(known, centre, win)
                changed = current.occupied_mask() != window.occupied_mask()
                if not changed.any():
                    return sdf, values, window
                # Obstacle changes beyond the MPC's reach (half the window minus the re-centring
                # distance) wait for the next recompute: mapping noise far away is frequent.
                reach = 0.5 * self.sim.local_window_m - self.sim.sdf_recentre_m
                xy = window.cell_to_world(np.argwhere(changed))
                if np.min(np.hypot(xy[:, 0] - pose[0], xy[:, 1] - pose[1])) > reach:
                    return sdf, values, window
        centre = np.asarray(pose[:2], dtype=float).copy()
        sdf, values, window = local_sdf(known, centre, win)
        self._sdf_cache = (sdf, values, window, centre)
        return sdf, values, window

    def _perturbed_start(self, start: np.ndarray, seed: int, checker: CollisionChecker):
        sim = self.sim
        if sim.start_noise_xy <= 0 and sim.start_noise_theta <= 0:
            return start
        rng = np.random.default_rng([int(seed), 7919])  # independent of the JAX noise streams
        std = np.array([sim.start_noise_xy, sim.start_noise_xy, sim.start_noise_theta])
        for _ in range(20):
            pose = start + std * rng.standard_normal(3)
            pose[2] = float(np.angle(np.exp(1j * pose[2])))
            if not checker.check(pose)[0]:
                return pose
        return start

    def planar_cloud(self, ranges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The planar scan as LiDAR-frame 3-D points (z = 0) and the LiDAR -> base_link
        transform at the mount height (what KISS-ICP takes without the 3-D LiDAR)."""
        from jaxwheel.sim.localization import lidar_to_base_matrix, planar_scan_points

        lidar = self.sim.lidar
        points = planar_scan_points(ranges, self.scanner.angles, lidar.range_min, lidar.range_max)
        return points, lidar_to_base_matrix(self.scanner.mount, float(self.robot.lidar_z))

    def _localization_summary(self, record: EpisodeRecord) -> dict:
        """The summary's ``localization`` (evo's ATE/RPE with sim.localization=lidar)."""
        if self.localizer is None:
            return {"mode": "true"}
        return self.localizer.summary(record.t, record.pose_true, record.pose_est)

    def controller_horizon(self) -> tuple[int, float]:
        """(N, model dt) of the controller's prediction (for moving-obstacle predictions)."""
        cfg = getattr(self.controller, "cfg", None)
        horizon = int(getattr(cfg, "horizon", getattr(self.controller, "horizon", 30)))
        return horizon, float(getattr(cfg, "dt", self.sim.dt))

    def _blocked(self, path_poses, pose, sdf_values, sdf_window) -> bool:
        """A newly seen obstacle within the inscribed radius of the path ahead of the chair."""
        from jaxwheel.planning.path import blocked_ahead  # (numba: imported when planning)

        return blocked_ahead(path_poses, pose, sdf_values, sdf_window, self.inscribed,
                             self.sim.blocked_check_distance_m)

    def _make_record(self, name, seed, start, goals, log: EpisodeLog, grid: OccupancyGrid,
                     crowd) -> EpisodeRecord:
        cfg = self.sim.lidar
        scans = None
        if log.scans_t:
            scans = ScanRecord(
                t=np.asarray(log.scans_t),
                ranges=np.stack(log.scans_r),
                mount_pose=np.stack(log.scans_p),
                angle_min=math.radians(cfg.angle_min_deg),
                angle_increment=cfg.angle_increment,
                range_min=cfg.range_min,
                range_max=cfg.range_max,
            )
        known = self.known.grid
        h, w = grid.shape
        known = OccupancyGrid(known.data[:h, :w], known.resolution, known.origin)
        steps = log.steps
        people_xy = people_radius = None
        if crowd is not None:
            people_xy = np.stack([np.asarray(p) for p in steps["people"]])
            people_radius = np.asarray(crowd.radii, float)
        return EpisodeRecord(
            name=name,
            seed=int(seed),
            controller=self.controller_name,
            dt=self.sim.dt,
            goals=goals,
            start=start,
            t=np.asarray(steps["t"]),
            pose_true=np.stack(steps["pose_true"]),
            pose_est=np.stack(steps["pose_est"]),
            command=np.stack(steps["command"]),
            velocity_true=np.stack(steps["vel_true"]),
            velocity_measured=np.stack(steps["vel_meas"]),
            status=steps["status"],
            goal_index=np.asarray(steps["goal_index"]),
            solve_ms=np.asarray(steps["solve_ms"]),
            clearance=np.asarray(steps["clearance"]),
            prediction=steps["prediction"],
            via_points=steps["via"],
            reference=steps["reference"],
            plans=log.plans,
            scans=scans,
            footprint=np.asarray(footprint_corners(replace(self.robot, footprint_padding=0.0))),
            lidar_mount=self.scanner.mount,
            true_map=grid,
            known_map=known,
            people_xy=people_xy,
            people_radius=people_radius,
            events=log.events,
        )


def _make_localizer(sim: SimConfig, robot: WheelchairParams):
    """KISS-ICP + wheel odometry with sim.localization=lidar (None: the chair's own estimate)."""
    if sim.localization != "lidar":
        return None
    from jaxwheel.sim.localization import Localizer, footprint_box

    return Localizer(sim.localizer, footprint_box(robot, sim.localizer.self_filter_margin_m))


def run_episode(
    grid: OccupancyGrid,
    start,
    goals,
    *,
    robot: WheelchairParams,
    sim: SimConfig,
    planner_cfg: Any,
    controller_cfg: Any = None,
    controller: LocalController | None = None,
    **kwargs,
) -> EpisodeSummary:
    """One episode from scratch (build a :class:`Navigator` and run); see ``Navigator.run``."""
    nav = Navigator(robot, sim, planner_cfg, controller_cfg, controller)
    return nav.run(grid, start, goals, **kwargs).summary
