"""The BARN challenge's metric: per-run score and the reference path behind it.

The challenge (Perille et al. 2020; ICRA BARN Navigation Challenge, its ``run.py``) scores a run

    score = success * t_opt / clip(t, 2 t_opt, 8 t_opt),    t_opt = L_ref / v_opt

with ``t`` the time to the goal, ``L_ref`` the world's reference path length and ``v_opt = 2 m/s``.
The challenge reads ``L_ref`` from the dataset's precomputed path files; our worlds are the same
cylinder fields rasterised to maps, so :func:`reference_path_length` recomputes it: an optimal
8-connected A* (:func:`jaxwheel.planning.astar`) over the cells farther than ``clearance_m`` from
any obstacle, then a line-of-sight shortcut of that cell path (any-angle length, so diagonal
staircases do not lengthen it). The default clearance is the Jackal's unpadded half-width: the
narrowest gap the robot's body can physically pass, as the dataset's paths assume a robot that fits.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from jaxwheel.errors import require
from jaxwheel.maps.grid import OccupancyGrid


@dataclass
class BarnScoreConfig:
    """Constants of the BARN metric (defaults = the challenge's ``run.py``)."""

    optimal_speed_mps: float = 2.0  # t_opt = reference length / this speed
    clip_low: float = 2.0  # the time is clipped to [clip_low, clip_high] x t_opt
    clip_high: float = 8.0
    # Reference path: cells closer than this to an obstacle are not allowed (Jackal half-width
    # 0.33 / 2 m, without the navigation stack's padding).
    clearance_m: float = 0.165
    occupied_threshold: int = 50  # occupancy (0..100) counted as an obstacle
    any_angle: bool = True  # shortcut the 8-connected A* path by line of sight

    def __post_init__(self) -> None:
        require(self.optimal_speed_mps > 0, "optimal_speed_mps",
                f"must be > 0 m/s, got {self.optimal_speed_mps}")
        require(0 < self.clip_low <= self.clip_high, "clip_low",
                f"must be in (0, clip_high], got {self.clip_low} (clip_high {self.clip_high})")
        require(self.clearance_m >= 0, "clearance_m", f"must be >= 0 m, got {self.clearance_m}")
        require(0 < self.occupied_threshold <= 100, "occupied_threshold",
                f"must be in 1..100, got {self.occupied_threshold}")


def barn_score(success, time_s, optimal_time_s, clip_low: float = 2.0, clip_high: float = 8.0):
    """Per-run BARN score; broadcasts over arrays. Failed runs score 0 whatever their time."""
    success = np.asarray(success, dtype=bool)
    t = np.asarray(time_s, dtype=float)
    t_opt = np.asarray(optimal_time_s, dtype=float)
    clipped = np.clip(t, clip_low * t_opt, clip_high * t_opt)
    # A failed run's time may be NaN; it must not leak into the score.
    ratio = np.where(success, t_opt / np.where(success, clipped, 1.0), 0.0)
    return ratio if ratio.ndim else float(ratio)


def _grid_point(grid: OccupancyGrid, xy) -> np.ndarray:
    """Continuous (row, col) of a world point (cell centres at +0.5)."""
    return grid.geometry.world_to_cell_float(np.asarray(xy, dtype=float))


def reference_path(
    grid: OccupancyGrid, start_xy, goal_xy, cfg: BarnScoreConfig | None = None
) -> np.ndarray:
    """The reference path (K, 2) in world (x, y) from ``start_xy`` to ``goal_xy``.

    Raises :class:`jaxwheel.planning.NoPathError` if no path keeps ``cfg.clearance_m`` (or start
    or goal lies closer than that to an obstacle).
    """
    from jaxwheel.maps.costmap import distance_transform
    from jaxwheel.planning import astar
    from jaxwheel.planning.path import shortcut

    cfg = cfg or BarnScoreConfig()
    obstacles = grid.data >= cfg.occupied_threshold
    distance = distance_transform(obstacles, float(grid.resolution))
    # Strictly farther than the clearance: a cell at exactly the half-width would touch.
    traversal = np.where(distance > cfg.clearance_m, 1.0, np.inf)
    start_rc = grid.world_to_cell(np.asarray(start_xy, dtype=float)[:2])
    goal_rc = grid.world_to_cell(np.asarray(goal_xy, dtype=float)[:2])
    cells, _ = astar(traversal, start_rc, goal_rc)
    points = cells.astype(float) + 0.5
    # The exact start and goal instead of their cells' centres.
    points[0] = _grid_point(grid, start_xy[:2])
    points[-1] = _grid_point(grid, goal_xy[:2])
    if cfg.any_angle and points.shape[0] > 2:
        points = shortcut(traversal, points, step=0.25, cost_rtol=0.0, max_length=float("inf"))
    rows, cols = points[:, 0], points[:, 1]
    centres = grid.cell_to_world(np.stack([rows - 0.5, cols - 0.5], axis=-1))
    return centres


def reference_path_length(
    grid: OccupancyGrid, start_xy, goal_xy, cfg: BarnScoreConfig | None = None
) -> float:
    """Length in metres of :func:`reference_path`."""
    path = reference_path(grid, start_xy, goal_xy, cfg)
    return float(np.sum(np.hypot(*np.diff(path, axis=0).T)))


def optimal_time(reference_length_m: float, cfg: BarnScoreConfig | None = None) -> float:
    cfg = cfg or BarnScoreConfig()
    return float(reference_length_m) / cfg.optimal_speed_mps


class ReferenceLengths:
    """Reference path lengths per (map, start, goal), computed once each (maps loaded lazily)."""

    def __init__(self, cfg: BarnScoreConfig | None = None):
        self.cfg = cfg or BarnScoreConfig()
        self._cache: dict[tuple, float] = {}

    def __call__(self, map_path: str, start_xy, goal_xy) -> float:
        from jaxwheel.maps.io import load_map

        key = (str(map_path), *np.round(np.asarray(start_xy[:2], float), 6),
               *np.round(np.asarray(goal_xy[:2], float), 6))
        if key not in self._cache:
            grid = load_map(map_path)
            self._cache[key] = reference_path_length(grid, start_xy, goal_xy, self.cfg)
        return self._cache[key]


def score_episodes(
    episodes: Iterable[Mapping[str, Any]],
    reference_m: Mapping[str, float],
    cfg: BarnScoreConfig | None = None,
) -> list[float]:
    """BARN score of each episode summary (``results.json`` rows).

    ``reference_m`` maps an episode ``name`` to its world's reference length; an episode whose
    name is missing scores NaN (the caller says which).
    """
    cfg = cfg or BarnScoreConfig()
    scores = []
    for ep in episodes:
        length = reference_m.get(str(ep.get("name")))
        if length is None or not math.isfinite(length):
            scores.append(float("nan"))
            continue
        t = ep.get("sim_time_s")
        t = float("nan") if t is None else float(t)
        scores.append(float(barn_score(ep.get("outcome") == "reached", t,
                                       optimal_time(length, cfg), cfg.clip_low, cfg.clip_high)))
    return scores


def barn_report(episodes: list[Mapping[str, Any]], scores: list[float]) -> dict[str, float]:
    """Success / collision / timeout rates, mean score and mean time as the challenge reports."""
    n = len(episodes)
    if n == 0:
        return {"episodes": 0}
    outcomes = [ep.get("outcome") for ep in episodes]
    times = [float(ep["sim_time_s"]) for ep in episodes
             if ep.get("outcome") == "reached" and ep.get("sim_time_s") is not None]
    finite = [s for s in scores if math.isfinite(s)]
    return {
        "episodes": n,
        "success": outcomes.count("reached") / n,
        "collision": outcomes.count("collision") / n,
        "timeout": outcomes.count("timeout") / n,
        # Anything else (safe stop, error) is neither of the challenge's three outcomes.
        "other": 1.0 - (outcomes.count("reached") + outcomes.count("collision")
                        + outcomes.count("timeout")) / n,
        "score": float(np.mean(finite)) if finite else float("nan"),
        "time_s": float(np.mean(times)) if times else float("nan"),
    }


# The challenge's published reference (shared/barn/README.md): move_base + DWA, 50 worlds x 10 runs.
PUBLISHED_DWA = {"success": 0.88, "collision": 0.048, "timeout": 0.072, "score": 0.1693,
                 "time_s": 33.5}

# The challenge's test sample: 50 worlds with equal spacing, indices 0, 6, ..., 294 (its test.sh).
CHALLENGE_SAMPLE = tuple(range(0, 300, 6))
# A disjoint tuning sample (3, 9, ..., 297): choose parameters here, report on CHALLENGE_SAMPLE.
TUNING_SAMPLE = tuple(range(3, 300, 6))
