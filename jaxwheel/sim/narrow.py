"""Narrow scenarios: doors, side doors off corridors, doors near a corner, gaps between desks.

Each scenario is a map (an :class:`~jaxwheel.maps.grid.OccupancyGrid`, 0 free / 100 occupied,
origin (0, 0)), a start and a goal pose, and a feasibility proof
(:func:`jaxwheel.sim.narrow_proof.prove`: a drivable path of the exact footprint rectangle
keeping ``proof.margin_m`` from every occupied cell, or the lattice search's exhaustion). Four
families (:data:`FAMILIES`), all drawn in whole cells so that a passage's clear width is a
number of free cells times the resolution:

- ``door``: two rooms, a door in the wall between them; the start faces the door within
  +-``heading_deg`` at a lateral offset up to ``lateral_offset_m`` from its axis;
- ``side_door``: a corridor along x, a door in its upper wall into a room (a 90 degree turn);
- ``corner_door``: as ``side_door``, but the corridor ends ``corner_distance_m`` beyond the
  door's far jamb, where the room's wall continues it (the door is that close to both corners);
- ``office_gap``: a room split by a row of desks from wall to wall whose only gap is
  ``gap_m`` wide, with further desks against the walls.

Every random number comes from ``numpy.random.default_rng([seed, family, index])``: a scenario
depends only on the seed, its family and its index (asking for more scenarios keeps the first
ones). ``infeasible_per_family`` of each family's scenarios draw their passage width from
``infeasible_width_m`` (below the footprint's width plus twice the margin) instead; whatever
the search says labels the scenario (``feasible``, expected outcome ``reached`` or
``safe_stop``).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from jaxwheel.errors import ConfigError
from jaxwheel.maps.grid import FREE, OCCUPIED, OccupancyGrid
from jaxwheel.maps.io import save_map
from jaxwheel.robot.params import WheelchairParams
from jaxwheel.sim.narrow_proof import UNKNOWN, Proof, pose_clear, prove

FAMILIES = ("door", "side_door", "corner_door", "office_gap")
BORDER = 0.1  # outer wall thickness (m)


# ----------------------------------------------------------------------------- configuration


def _check_range(value: list[float], where: str, low: float, high: float) -> None:
    """ConfigError unless ``value`` is [lo, hi] with low <= lo <= hi <= high."""
    if len(value) != 2 or not all(isinstance(v, int | float) for v in value):
        raise ConfigError(f"{where}: must be a range [lo, hi] of two numbers, got {value!r}")
    lo, hi = float(value[0]), float(value[1])
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise ConfigError(f"{where}: must be [lo, hi] with lo <= hi, got {value!r}")
    if lo < low or hi > high:
        raise ConfigError(f"{where}: {value!r} is outside what the family can build: "
                          f"[{low:g}, {high:g}] m")


@dataclass
class DoorFamily:
    """Two ``room_depth_m`` x ``room_height_m`` rooms, a door in the wall between them."""

    width_m: list[float] = field(default_factory=lambda: [0.70, 1.00])
    wall_m: list[float] = field(default_factory=lambda: [0.10, 0.20])
    room_depth_m: float = 3.0
    room_height_m: float = 5.0
    door_offset_m: float = 0.3  # door centre within +- this of the wall's middle
    lateral_offset_m: float = 1.5  # start's distance from the door axis, up to this
    heading_deg: float = 60.0  # start heading within +- this of the door axis
    start_distance_m: list[float] = field(default_factory=lambda: [1.6, 2.2])  # from the wall
    goal_distance_m: list[float] = field(default_factory=lambda: [1.2, 2.0])
    goal_offset_m: float = 1.0
    goal_heading_deg: float = 30.0

    def check(self, where: str) -> None:
        _check_range(self.width_m, f"{where}.width_m", 0.05,
                     self.room_height_m - 2 * self.door_offset_m - 0.2)
        _check_range(self.wall_m, f"{where}.wall_m", 0.05, 0.5)
        _check_range(self.start_distance_m, f"{where}.start_distance_m", 0.5,
                     self.room_depth_m - 0.5)
        _check_range(self.goal_distance_m, f"{where}.goal_distance_m", 0.5,
                     self.room_depth_m - 0.5)
        if not 0 <= self.lateral_offset_m <= self.room_height_m / 2 - 0.5:
            raise ConfigError(f"{where}.lateral_offset_m: must be in [0, room_height_m / 2 - "
                              f"0.5] = [0, {self.room_height_m / 2 - 0.5:g}], got "
                              f"{self.lateral_offset_m}")
        if not 0 <= self.heading_deg <= 180 or not 0 <= self.goal_heading_deg <= 180:
            raise ConfigError(f"{where}.heading_deg / goal_heading_deg: must be in [0, 180]")


@dataclass
class CorridorFamily:
    """A corridor along x (``corridor_width_m``), a door in its upper wall into a room;
    ``corner_distance_m`` (corner_door only): from the door's far jamb to the corridor's end."""

    corridor_width_m: list[float] = field(default_factory=lambda: [1.4, 1.8])
    width_m: list[float] = field(default_factory=lambda: [0.80, 1.00])
    corner_distance_m: list[float] = field(default_factory=lambda: [0.3, 0.6])
    wall_m: list[float] = field(default_factory=lambda: [0.10, 0.20])
    corridor_length_m: float = 6.0
    room_width_m: float = 3.5
    room_depth_m: float = 3.0
    door_x_m: list[float] = field(default_factory=lambda: [3.5, 4.0])  # side_door: door centre
    start_x_m: list[float] = field(default_factory=lambda: [0.8, 1.4])
    start_heading_deg: float = 20.0  # start heading within +- this of the corridor axis
    goal_distance_m: list[float] = field(default_factory=lambda: [1.2, 2.0])  # into the room
    goal_heading_deg: float = 30.0  # goal heading within +- this of the door axis

    def check(self, where: str) -> None:
        _check_range(self.corridor_width_m, f"{where}.corridor_width_m", 0.7, 4.0)
        _check_range(self.width_m, f"{where}.width_m", 0.05, self.room_width_m - 1.0)
        _check_range(self.corner_distance_m, f"{where}.corner_distance_m", 0.05, 1.5)
        _check_range(self.wall_m, f"{where}.wall_m", 0.05, 0.5)
        _check_range(self.door_x_m, f"{where}.door_x_m", self.start_x_m[1] + 1.5,
                     self.corridor_length_m - 1.0)
        _check_range(self.start_x_m, f"{where}.start_x_m", 0.6, self.corridor_length_m - 2.0)
        _check_range(self.goal_distance_m, f"{where}.goal_distance_m", 0.6,
                     self.room_depth_m - 0.6)


@dataclass
class OfficeFamily:
    """A ``room_m`` office split by a row of desks (``desk_depth_m`` deep, ``desk_length_m``
    long) from wall to wall, with one ``gap_m`` gap; ``extra_desks`` against the walls."""

    gap_m: list[float] = field(default_factory=lambda: [0.75, 0.90])
    room_m: list[float] = field(default_factory=lambda: [6.0, 4.5])
    desk_depth_m: list[float] = field(default_factory=lambda: [0.6, 0.8])
    desk_length_m: list[float] = field(default_factory=lambda: [1.0, 1.6])
    desk_jitter_m: float = 0.05  # desks of the row stand up to this out of line
    extra_desks: int = 2
    heading_deg: float = 60.0  # start heading within +- this of the gap axis

    def check(self, where: str) -> None:
        if len(self.room_m) != 2 or min(self.room_m) < 3.0:
            raise ConfigError(f"{where}.room_m: must be [width, height], each >= 3 m, got "
                              f"{self.room_m!r}")
        _check_range(self.gap_m, f"{where}.gap_m", 0.05, self.room_m[1] - 2.4)
        _check_range(self.desk_depth_m, f"{where}.desk_depth_m", 0.3, 1.5)
        _check_range(self.desk_length_m, f"{where}.desk_length_m", 0.4, 3.0)
        if not 0 <= self.desk_jitter_m < self.desk_depth_m[0] / 2:
            raise ConfigError(f"{where}.desk_jitter_m: must be in [0, desk_depth_m[0] / 2), "
                              f"got {self.desk_jitter_m}")
        if self.extra_desks < 0:
            raise ConfigError(f"{where}.extra_desks: must be >= 0, got {self.extra_desks}")


@dataclass
class ProofConfig:
    """The feasibility search (jaxwheel.sim.narrow_proof)."""

    margin_m: float = 0.03  # exact footprint clearance every pose of the proof keeps
    max_step: int = 3  # lattice headings: integer vectors up to this (3: 32 headings)
    sample_step_m: float = 0.01  # max footprint motion between collision samples
    rotation_cost_m_per_rad: float = 0.1
    heuristic_weight: float = 1.0  # > 1: faster, paths no longer the lattice's shortest
    max_expansions: int = 3_000_000  # exhausted -> "unknown": the scenario is redrawn

    def check(self, where: str) -> None:
        if not 0 <= self.margin_m < 0.5:
            raise ConfigError(f"{where}.margin_m: must be in [0, 0.5) m, got {self.margin_m}")
        if not 1 <= self.max_step <= 6:
            raise ConfigError(f"{where}.max_step: must be in 1..6, got {self.max_step}")
        if not 0 < self.sample_step_m <= 0.1:
            raise ConfigError(f"{where}.sample_step_m: must be in (0, 0.1] m, got "
                              f"{self.sample_step_m}")
        if self.heuristic_weight < 1 or self.max_expansions < 1 or \
                self.rotation_cost_m_per_rad < 0:
            raise ConfigError(f"{where}: heuristic_weight must be >= 1, max_expansions >= 1, "
                              "rotation_cost_m_per_rad >= 0")


@dataclass
class NarrowConfig:
    """What :func:`generate` builds (the ``narrow`` section of configs/generate_narrow.yaml)."""

    seed: int = 0
    families: list[str] = field(default_factory=lambda: list(FAMILIES))
    per_family: int = 12
    infeasible_per_family: int = 2  # of per_family, with a width from infeasible_width_m
    infeasible_width_m: list[float] = field(default_factory=lambda: [0.45, 0.60])
    resolution_m: float = 0.05
    end_clearance_m: float = 0.2  # exact footprint clearance of the start and goal poses
    attempts: int = 50  # draws per scenario before giving up (start/goal in a wall, ...)
    time_limit_base_s: float = 60.0  # time limit: base + per_m x proof length (or distance)
    time_limit_per_m_s: float = 10.0
    door: DoorFamily = field(default_factory=DoorFamily)
    side_door: CorridorFamily = field(default_factory=CorridorFamily)
    corner_door: CorridorFamily = field(default_factory=CorridorFamily)
    office_gap: OfficeFamily = field(default_factory=OfficeFamily)
    proof: ProofConfig = field(default_factory=ProofConfig)

    def __post_init__(self) -> None:
        self.check("narrow")

    def check(self, where: str) -> None:
        unknown = [f for f in self.families if f not in FAMILIES]
        if unknown or not self.families:
            raise ConfigError(f"{where}.families: must be a non-empty list of {list(FAMILIES)}, "
                              f"got {list(self.families)!r}")
        if isinstance(self.per_family, bool) or self.per_family <= 0:
            raise ConfigError(f"{where}.per_family: must be an integer > 0, got "
                              f"{self.per_family!r}")
        if not 0 <= self.infeasible_per_family <= self.per_family:
            raise ConfigError(f"{where}.infeasible_per_family: must be in [0, per_family = "
                              f"{self.per_family}], got {self.infeasible_per_family}")
        if not 0.01 <= self.resolution_m <= 0.1:
            raise ConfigError(f"{where}.resolution_m: must be in [0.01, 0.1] m, got "
                              f"{self.resolution_m}")
        if self.end_clearance_m < 0 or self.attempts < 1 or self.time_limit_base_s <= 0 \
                or self.time_limit_per_m_s < 0:
            raise ConfigError(f"{where}: end_clearance_m must be >= 0, attempts >= 1, "
                              "time_limit_base_s > 0, time_limit_per_m_s >= 0")
        _check_range(self.infeasible_width_m, f"{where}.infeasible_width_m", 0.05, 2.0)
        for name in FAMILIES:
            getattr(self, name).check(f"{where}.{name}")
        if "corner_door" in self.families:
            c = self.corner_door
            if c.width_m[1] + c.corner_distance_m[1] > c.room_width_m - 0.5:
                raise ConfigError(f"{where}.corner_door: width_m + corner_distance_m up to "
                                  f"{c.width_m[1] + c.corner_distance_m[1]:g} m does not fit "
                                  f"the room_width_m {c.room_width_m:g} m less 0.5 m")
        self.proof.check(f"{where}.proof")


# ----------------------------------------------------------------------------- drawing


class Canvas:
    """A map in whole cells, origin (0, 0): starts occupied; rectangles in metres are snapped to
    the cell grid (x0..x1 covers columns round(x0 / res) .. round(x1 / res) - 1)."""

    def __init__(self, width_m: float, height_m: float, resolution: float):
        self.res = resolution
        self.data = np.full((self.cells(height_m), self.cells(width_m)), OCCUPIED, np.int8)

    def cells(self, metres: float) -> int:
        return int(round(metres / self.res))

    def _fill(self, x0: float, x1: float, y0: float, y1: float, value: int) -> Canvas:
        self.data[self.cells(y0):self.cells(y1), self.cells(x0):self.cells(x1)] = value
        return self

    def free(self, x0: float, x1: float, y0: float, y1: float) -> Canvas:
        return self._fill(x0, x1, y0, y1, FREE)

    def box(self, x0: float, x1: float, y0: float, y1: float) -> Canvas:
        return self._fill(x0, x1, y0, y1, OCCUPIED)

    def grid(self) -> OccupancyGrid:
        return OccupancyGrid(self.data.copy(), self.res, (0.0, 0.0, 0.0))


def snap(value: float, res: float) -> float:
    """``value`` rounded to a whole number of cells."""
    return round(value / res) * res


def centre(value: float, res: float) -> float:
    """The cell centre nearest ``value`` (poses sit on cell centres, as the proof needs)."""
    return (math.floor(value / res) + 0.5) * res


def clear_width(grid: OccupancyGrid, passage: dict[str, Any]) -> float:
    """The rasterised clear width (m) of a passage: the fewest free cells, over the cell lines
    crossing it, in the free run through its centre, times the resolution.

    ``passage``: ``centre`` [x, y], ``axis`` ("x": driven through along x, so the width runs
    along y; "y": the other way), ``depth`` [lo, hi] (m, along the axis: the wall or desks)."""
    res = grid.resolution
    free = grid.data == FREE
    cx, cy = passage["centre"]
    lo, hi = passage["depth"]
    lines = range(int(round(lo / res)), int(round(hi / res)))
    if passage["axis"] == "y":
        free, cx, cy = free.T, cy, cx
    best = None
    for line in lines:
        col = free[:, line]
        i = int(math.floor(cy / res))
        if not col[i]:
            return 0.0
        a, b = i, i
        while a > 0 and col[a - 1]:
            a -= 1
        while b < len(col) - 1 and col[b + 1]:
            b += 1
        n = b - a + 1
        best = n if best is None else min(best, n)
    return (best or 0) * res


# ----------------------------------------------------------------------------- the families


def _uniform(rng: np.random.Generator, bounds) -> float:
    return float(rng.uniform(bounds[0], bounds[1]))


def _wrap(a: float) -> float:
    return math.remainder(a, 2 * math.pi)


def door_scenario(rng: np.random.Generator, fam: DoorFamily, width: float, res: float) -> dict:
    """Two rooms side by side along x, a door of ``width`` in the wall between them."""
    wall = snap(_uniform(rng, fam.wall_m), res)
    depth, height = fam.room_depth_m, fam.room_height_m
    x_wall = BORDER + depth
    mid = BORDER + height / 2 + fam.door_offset_m * float(rng.uniform(-1, 1))
    y0 = snap(mid - width / 2, res)
    y1 = y0 + snap(width, res)
    c = Canvas(2 * BORDER + 2 * depth + wall, 2 * BORDER + height, res)
    c.free(BORDER, x_wall, BORDER, BORDER + height)
    c.free(x_wall + wall, x_wall + wall + depth, BORDER, BORDER + height)
    c.free(x_wall, x_wall + wall, y0, y1)
    yd = 0.5 * (y0 + y1)
    offset = fam.lateral_offset_m * float(rng.uniform(-1, 1))
    heading = math.radians(fam.heading_deg) * float(rng.uniform(-1, 1))
    start = (x_wall - _uniform(rng, fam.start_distance_m), yd + offset, heading)
    goal_heading = math.radians(fam.goal_heading_deg) * float(rng.uniform(-1, 1))
    goal = (x_wall + wall + _uniform(rng, fam.goal_distance_m),
            yd + fam.goal_offset_m * float(rng.uniform(-1, 1)), goal_heading)
    return {"grid": c.grid(), "start": start, "goal": goal,
            "passage": {"centre": [x_wall + wall / 2, yd], "axis": "x",
                        "depth": [x_wall, x_wall + wall]},
            "params": {"width_m": width, "wall_m": wall, "lateral_offset_m": offset,
                       "start_heading_deg": math.degrees(heading)}}


def corridor_scenario(rng: np.random.Generator, fam: CorridorFamily, width: float, res: float,
                      corner: bool) -> dict:
    """A corridor along x, a door of ``width`` in its upper wall into a room above; with
    ``corner`` the corridor and the room end ``corner_distance_m`` beyond the door."""
    wall = snap(_uniform(rng, fam.wall_m), res)
    cw = snap(_uniform(rng, fam.corridor_width_m), res)
    w = snap(width, res)
    if corner:
        gap = snap(_uniform(rng, fam.corner_distance_m), res)
        end = BORDER + fam.corridor_length_m
        x1 = end - gap
        x0 = x1 - w
        room = (end - fam.room_width_m, end)
    else:
        gap = None
        x0 = snap(_uniform(rng, fam.door_x_m) - w / 2, res)
        x1 = x0 + w
        half = fam.room_width_m / 2
        room = (snap(0.5 * (x0 + x1) - half, res), snap(0.5 * (x0 + x1) + half, res))
    y_wall = BORDER + cw
    top = y_wall + wall + fam.room_depth_m
    c = Canvas(2 * BORDER + fam.corridor_length_m, top + BORDER, res)
    c.free(BORDER, BORDER + fam.corridor_length_m, BORDER, y_wall)
    c.free(room[0], room[1], y_wall + wall, top)
    c.free(x0, x1, y_wall, y_wall + wall)
    xd = 0.5 * (x0 + x1)
    heading = math.radians(fam.start_heading_deg) * float(rng.uniform(-1, 1))
    start = (BORDER + _uniform(rng, fam.start_x_m), BORDER + cw / 2 + 0.2 * rng.uniform(-1, 1),
             heading)
    goal_heading = math.pi / 2 + math.radians(fam.goal_heading_deg) * float(rng.uniform(-1, 1))
    goal_x = xd + float(rng.uniform(-0.5, 0.5)) if not corner else \
        min(xd + float(rng.uniform(-0.5, 0.5)), room[1] - 0.7)
    goal = (goal_x, y_wall + wall + _uniform(rng, fam.goal_distance_m), goal_heading)
    params = {"width_m": width, "corridor_width_m": cw, "wall_m": wall,
              "start_heading_deg": math.degrees(heading)}
    if corner:
        params["corner_distance_m"] = gap
    return {"grid": c.grid(), "start": start, "goal": goal,
            "passage": {"centre": [xd, y_wall + wall / 2], "axis": "y",
                        "depth": [y_wall, y_wall + wall]},
            "params": params}


def office_scenario(rng: np.random.Generator, fam: OfficeFamily, gap: float, res: float) -> dict:
    """An office split along x by a row of desks from wall to wall with one gap of ``gap``."""
    rw, rh = fam.room_m
    c = Canvas(2 * BORDER + rw, 2 * BORDER + rh, res)
    c.free(BORDER, BORDER + rw, BORDER, BORDER + rh)
    x_row = snap(BORDER + rw / 2 + float(rng.uniform(-0.3, 0.3)), res)
    g = snap(gap, res)
    g0 = snap(float(rng.uniform(BORDER + 1.2, BORDER + rh - 1.2 - g)), res)
    g1 = g0 + g
    desks = []
    for lo, hi in ((BORDER, g0), (g1, BORDER + rh)):  # the row's two halves, desk by desk
        edges = [hi] if lo == BORDER else [lo]
        while (edges[-1] > lo + 1e-9) if lo == BORDER else (edges[-1] < hi - 1e-9):
            length = snap(_uniform(rng, fam.desk_length_m), res)
            edges.append(max(edges[-1] - length, lo) if lo == BORDER
                         else min(edges[-1] + length, hi))
        for a, b in zip(edges[:-1], edges[1:], strict=True):
            depth = snap(_uniform(rng, fam.desk_depth_m), res)
            dx = snap(fam.desk_jitter_m * float(rng.uniform(-1, 1)), res)
            box = (x_row + dx - depth / 2, x_row + dx + depth / 2, min(a, b), max(a, b))
            desks.append(box)
            c.box(*box)
    gap_desks = [d for d in desks if d[3] == g0 or d[2] == g1]  # the two beside the gap
    inner = (max(d[0] for d in gap_desks), min(d[1] for d in gap_desks))
    yg = 0.5 * (g0 + g1)
    start = (BORDER + float(rng.uniform(0.9, x_row - BORDER - 1.6)), yg + float(
        rng.uniform(-1.2, 1.2)), math.radians(fam.heading_deg) * float(rng.uniform(-1, 1)))
    goal = (x_row + float(rng.uniform(1.6, BORDER + rw - x_row - 0.9)),
            yg + float(rng.uniform(-1.2, 1.2)), float(rng.uniform(-math.pi, math.pi)))
    for _ in range(fam.extra_desks):  # against the outer walls, clear of start and goal
        side = int(rng.integers(4))
        length, depth = _uniform(rng, fam.desk_length_m), _uniform(rng, fam.desk_depth_m)
        if side < 2:  # bottom / top wall, somewhere along x
            x = float(rng.uniform(BORDER, BORDER + rw - length))
            y = BORDER if side == 0 else BORDER + rh - depth
            box = (x, x + length, y, y + depth)
        else:
            y = float(rng.uniform(BORDER, BORDER + rh - length))
            x = BORDER if side == 2 else BORDER + rw - depth
            box = (x, x + depth, y, y + length)
        if box[1] > x_row - 1.0 and box[0] < x_row + 1.0:
            continue  # keeps the gap's approach open
        box = tuple(snap(v, res) for v in box)
        if any(math.hypot(max(box[0] - p[0], 0, p[0] - box[1]),
                          max(box[2] - p[1], 0, p[1] - box[3])) < 1.2 for p in (start, goal)):
            continue
        c.box(*box)
    return {"grid": c.grid(), "start": start, "goal": goal,
            "passage": {"centre": [0.5 * (inner[0] + inner[1]), yg], "axis": "x",
                        "depth": list(inner)},
            "params": {"width_m": gap, "row_x_m": x_row,
                       "start_heading_deg": math.degrees(start[2])}}


# ----------------------------------------------------------------------------- scenarios


@dataclass
class Scenario:
    """One generated scenario: its map, poses, passage, proof and labels."""

    name: str
    family: str
    grid: OccupancyGrid
    start: tuple[float, float, float]
    goal: tuple[float, float, float]
    params: dict[str, Any]
    passage: dict[str, Any]
    clear_width_m: float
    required_width_m: float
    proof: Proof

    @property
    def feasible(self) -> bool:
        return self.proof.feasible

    @property
    def expected_outcome(self) -> str:
        return "reached" if self.feasible else "safe_stop"


def footprint_rect(robot: WheelchairParams) -> tuple[float, float, float]:
    """The bare chassis rectangle (x_min, x_max, half_width) about the rear axle."""
    return (float(robot.footprint_x_min), float(robot.footprint_x_max),
            float(robot.footprint_half_width))


def _draw(family: str, rng: np.random.Generator, cfg: NarrowConfig, width_range) -> dict:
    width = _uniform(rng, width_range)
    res = cfg.resolution_m
    if family == "door":
        return door_scenario(rng, cfg.door, width, res)
    if family == "side_door":
        return corridor_scenario(rng, cfg.side_door, width, res, corner=False)
    if family == "corner_door":
        return corridor_scenario(rng, cfg.corner_door, width, res, corner=True)
    return office_scenario(rng, cfg.office_gap, width, res)


def _width_range(family: str, cfg: NarrowConfig) -> list[float]:
    fam = getattr(cfg, family)
    return fam.gap_m if family == "office_gap" else fam.width_m


def _ends_clear(grid: OccupancyGrid, poses, rect, need: float) -> bool:
    """Whether every pose's exact footprint keeps ``need`` from the obstacles."""
    return all(pose_clear(grid, p, rect, need) for p in poses)


def make_scenario(cfg: NarrowConfig, family: str, index: int, robot: WheelchairParams
                  ) -> Scenario:
    """Scenario ``index`` of ``family``: drawn (redrawn while its start or goal lacks
    ``end_clearance_m`` or the proof's budget runs out) and proved."""
    fam_i = FAMILIES.index(family)
    rng = np.random.default_rng([cfg.seed, fam_i, index])
    infeasible = index < cfg.infeasible_per_family
    width_range = cfg.infeasible_width_m if infeasible else _width_range(family, cfg)
    rect = footprint_rect(robot)
    res = cfg.resolution_m
    p = cfg.proof
    for _ in range(cfg.attempts):
        drawn = _draw(family, rng, cfg, width_range)
        start = (centre(drawn["start"][0], res), centre(drawn["start"][1], res),
                 _wrap(drawn["start"][2]))
        goal = (centre(drawn["goal"][0], res), centre(drawn["goal"][1], res),
                _wrap(drawn["goal"][2]))
        grid = drawn["grid"]
        if not _ends_clear(grid, (start, goal), rect, cfg.end_clearance_m):
            continue
        proof = prove(grid, start, goal, rect, p.margin_m, p.max_step, p.sample_step_m,
                      p.rotation_cost_m_per_rad, p.heuristic_weight, p.max_expansions)
        if proof.status == UNKNOWN:
            continue
        return Scenario(f"{family}_{index:02d}", family, grid, start, goal, drawn["params"],
                        drawn["passage"], clear_width(grid, drawn["passage"]),
                        2 * rect[2] + 2 * p.margin_m, proof)
    raise ConfigError(f"narrow.{family}: no usable scenario {index} in {cfg.attempts} draws "
                      f"(start or goal closer than end_clearance_m = {cfg.end_clearance_m} m "
                      "to a wall, or the proof's max_expansions ran out); widen the family's "
                      "rooms or raise narrow.attempts")


def generate(cfg: NarrowConfig, robot: WheelchairParams | None = None) -> list[Scenario]:
    """Every scenario of ``cfg``: ``per_family`` of each family, in family then index order."""
    robot = robot or WheelchairParams()
    return [make_scenario(cfg, family, i, robot) for family in cfg.families
            for i in range(cfg.per_family)]


# ----------------------------------------------------------------------------- writing


def _round(values, digits: int = 4) -> list[float]:
    return [round(float(v), digits) for v in values]


def suite_entry(s: Scenario, map_path: str, cfg: NarrowConfig) -> dict[str, Any]:
    """The suite JSON entry of a scenario (jaxwheel.sim.suite's fields plus the labels)."""
    length = s.proof.path_length_m if s.feasible else math.dist(s.start[:2], s.goal[:2])
    params = {k: round(float(v), 4) for k, v in s.params.items()}
    return {
        "name": s.name, "map": map_path, "start": _round(s.start), "goal": _round(s.goal),
        "time_limit_s": float(math.ceil(cfg.time_limit_base_s + cfg.time_limit_per_m_s * length)),
        "family": s.family, "params": params,
        "passage": {"centre": _round(s.passage["centre"], 3), "axis": s.passage["axis"]},
        "clear_width_m": round(s.clear_width_m, 4),
        "required_width_m": round(s.required_width_m, 4),
        "feasible": s.feasible, "expected_outcome": s.expected_outcome,
        "proof": {"status": s.proof.status, "margin_m": cfg.proof.margin_m,
                  "path_length_m": None if not s.feasible else round(s.proof.path_length_m, 3),
                  "rotation_rad": None if not s.feasible else round(s.proof.rotation_rad, 3),
                  "expansions": s.proof.expansions},
    }


def write_suite(scenarios: list[Scenario], suite_path: str | os.PathLike,
                map_dir: str | os.PathLike, cfg: NarrowConfig) -> Path:
    """Each scenario's map as ``map_dir/<name>.yaml`` + lossless PNG, and the suite JSON (map
    paths relative to it, the generator's settings under ``generator``)."""
    suite_path, map_dir = Path(suite_path), Path(map_dir)
    map_dir.mkdir(parents=True, exist_ok=True)
    suite_path.parent.mkdir(parents=True, exist_ok=True)
    episodes = []
    for s in scenarios:
        yaml_path = save_map(s.grid, map_dir / f"{s.name}.yaml", image_format="png")
        rel = os.path.relpath(yaml_path.resolve(), suite_path.resolve().parent)
        episodes.append(suite_entry(s, rel, cfg))
    doc = {"generator": {"app": "jaxwheel-generate-narrow", "narrow": asdict(cfg)},
           "episodes": episodes}
    suite_path.write_text(json.dumps(doc, indent=1) + "\n")
    return suite_path
