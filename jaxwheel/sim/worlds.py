"""Generated true worlds for the simulator: the paper's corridor, the lab loop, doorways, offices.

Every world is an :class:`~jaxwheel.maps.grid.OccupancyGrid` (0 free / 100 occupied, 0.05 m per
cell) drawn from axis-aligned rectangles and discs in metres, so a map is exactly reproducible from
its function and arguments (``experiments/make_worlds.py`` writes them as ROS maps to
``configs/worlds/``). All sizes are chosen for the WHILL footprint (0.985 x 0.554 m, rotation
centre at the rear axle, x in [-0.25, 0.735]): passages are at least ~0.85 m wide and every place
the chair turns around leaves the ~0.79 m radius its front corners sweep about the rear axle.

The module also holds the numpy feasibility tools the tests and the suite generator use:
:func:`footprint_clearance` (distance from the exact footprint rectangle to occupied cells) and
:func:`config_space_components` (connected components of the free (x, y, theta) configuration
space of the footprint; a unicycle that may reverse can follow any path in it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage, signal

from jaxwheel.maps.grid import FREE, OCCUPIED, OccupancyGrid
from jaxwheel.robot.footprint import circumscribed_radius, footprint_corners
from jaxwheel.robot.params import WheelchairParams
from jaxwheel.sim.config import DisturbanceZone

RESOLUTION = 0.05
WALL = 0.15  # interior wall thickness [m]


class _Canvas:
    """Draw a world in metres: start fully occupied, carve free rectangles, add obstacles."""

    def __init__(self, x_min: float, x_max: float, y_min: float, y_max: float,
                 resolution: float = RESOLUTION, fill: int = OCCUPIED):
        self.res = float(resolution)
        self.x0 = round(x_min / self.res) * self.res
        self.y0 = round(y_min / self.res) * self.res
        cols = int(round((x_max - self.x0) / self.res))
        rows = int(round((y_max - self.y0) / self.res))
        self.data = np.full((rows, cols), fill, dtype=np.int8)
        self.xc = self.x0 + (np.arange(cols) + 0.5) * self.res
        self.yc = self.y0 + (np.arange(rows) + 0.5) * self.res

    def _rect_mask(self, x0: float, x1: float, y0: float, y1: float) -> np.ndarray:
        cx = (self.xc >= min(x0, x1)) & (self.xc <= max(x0, x1))
        cy = (self.yc >= min(y0, y1)) & (self.yc <= max(y0, y1))
        return cy[:, None] & cx[None, :]

    def free(self, x0: float, x1: float, y0: float, y1: float) -> _Canvas:
        self.data[self._rect_mask(x0, x1, y0, y1)] = FREE
        return self

    def box(self, x0: float, x1: float, y0: float, y1: float) -> _Canvas:
        self.data[self._rect_mask(x0, x1, y0, y1)] = OCCUPIED
        return self

    def disc(self, x: float, y: float, radius: float) -> _Canvas:
        d2 = (self.xc[None, :] - x) ** 2 + (self.yc[:, None] - y) ** 2
        self.data[d2 <= radius**2] = OCCUPIED
        return self

    def border(self, thickness: float = 0.1) -> _Canvas:
        n = max(1, int(round(thickness / self.res)))
        self.data[:n, :] = OCCUPIED
        self.data[-n:, :] = OCCUPIED
        self.data[:, :n] = OCCUPIED
        self.data[:, -n:] = OCCUPIED
        return self

    def grid(self) -> OccupancyGrid:
        return OccupancyGrid(self.data.copy(), self.res, (self.x0, self.y0, 0.0))


# --------------------------------------------------------------------------------------------
# The paper's Gazebo corridor (section 4.2, Figs. 7-9)

PAPER_START = (-2.0, -0.5, 0.0)
PAPER_GOAL = (4.9, 0.5, 0.0)


def paper_corridor() -> OccupancyGrid:
    """Start room, a cabinet to avoid, a 1.4 m corridor with an S-bend (jog), a goal room.

    Start (-2.0, -0.5, 0) lies in a 4.3 x 3.4 m room; a 0.5 x 0.9 m cabinet stands right on the
    start line 1 m ahead of the chair's front, so the chair must swing below (or above) it. The
    corridor leaves the room centred on y = -0.55 and, after a jog whose walls form four corners,
    continues centred on y = +0.55 into a goal room holding the goal (4.9, 0.5, 0).
    """
    c = _Canvas(-4.0, 7.0, -2.7, 2.3)
    c.free(-3.5, 0.8, -2.2, 1.2)  # start room
    c.free(0.8, 2.2, -1.25, 0.15)  # corridor 1, 1.4 m wide
    c.free(2.2, 3.4, -1.25, 1.25)  # jog: walls step by 1.1 m, four corners
    c.free(3.4, 4.4, -0.15, 1.25)  # corridor 2, 1.4 m wide
    c.free(4.4, 6.5, -0.8, 1.8)  # goal room
    c.box(-0.7, -0.2, -0.6, 0.3)  # cabinet on the start line
    return c.grid()


# --------------------------------------------------------------------------------------------
# The lab loop (section 4.3, Figs. 13-17)

LAB_START = (0.0, 0.0, 0.0)
LAB_DOOR_X = 2.0  # west face of the lab's east wall
LAB_DOOR_WIDTH = 0.95
LAB_CORRIDOR_WIDTH = 1.5
LAB_CORRIDOR_END = 16.0  # where the elevator lobby begins
# The user's goal sequence: through the door, past the trash cans, turn around at the elevator,
# a goal the user clicked inside the corridor's north wall (the LiDAR had not seen it), back home.
LAB_GOALS = (
    (4.0, 0.0, 0.0),
    (14.5, 0.0, 0.0),
    (17.4, 0.0, np.pi),
    (8.0, 0.76, np.pi),  # in the north wall's first cell row (y in [0.75, 0.80])
    (-0.5, 0.0, np.pi),
)
LAB_GOAL_IN_WALL = 3  # index into LAB_GOALS


def lab_loop() -> tuple[OccupancyGrid, tuple[DisturbanceZone, ...]]:
    """Lab room -> 0.95 m door with a threshold -> 1.5 m corridor with trash cans -> elevator lobby.

    Returns the grid and the door threshold's disturbance zone. The lab (x in [-3, 2], y in
    [-2.5, 2.5]) has desks along its walls; its east wall (x in [2.0, 2.15]) has the door centred
    on y = 0; the corridor runs east to x = 16 with three 0.36 m trash cans against alternating
    walls; the 3 x 3 m elevator lobby at its end lets the chair turn in place.
    """
    half_door = LAB_DOOR_WIDTH / 2
    half_corr = LAB_CORRIDOR_WIDTH / 2
    c = _Canvas(-3.5, 19.5, -3.0, 3.0)
    c.free(-3.0, LAB_DOOR_X, -2.5, 2.5)  # lab
    c.free(LAB_DOOR_X, LAB_DOOR_X + WALL, -half_door, half_door)  # door
    c.free(LAB_DOOR_X + WALL, LAB_CORRIDOR_END, -half_corr, half_corr)  # corridor
    c.free(LAB_CORRIDOR_END, 19.0, -1.5, 1.5)  # elevator lobby
    # Lab furniture, away from the start and the door.
    c.box(-3.0, -1.6, 1.7, 2.5)  # desk
    c.box(-1.0, 0.6, -2.5, -1.8)  # desk
    c.box(-3.0, -2.4, -1.0, 0.6)  # shelf on the west wall
    # Trash cans (0.36 m square bins) against alternating corridor walls.
    for x, side in ((5.5, 1), (9.0, -1), (12.5, 1)):
        y_wall = side * half_corr
        c.box(x - 0.18, x + 0.18, y_wall - side * 0.36, y_wall)
    threshold = DisturbanceZone(
        x_min=round(LAB_DOOR_X - 0.05, 6), x_max=round(LAB_DOOR_X + WALL + 0.05, 6),
        y_min=-half_door, y_max=half_door,
        name="door_threshold",
    )
    return c.grid(), (threshold,)


# --------------------------------------------------------------------------------------------
# People corridor: wide enough to pass a pedestrian, with a crossing corridor

PEOPLE_START = (1.0, 0.0, 0.0)
PEOPLE_GOAL = (12.5, 0.0, 0.0)


def crossing_corridor(width: float = 2.5, length: float = 14.0, cross_width: float = 1.6,
                      cross_x: float = 6.0) -> OccupancyGrid:
    """A corridor along x (y in [-width/2, width/2]) crossed at ``cross_x`` by a second one."""
    c = _Canvas(-0.5, length + 0.5, -4.5, 4.5)
    c.free(0.0, length, -width / 2, width / 2)
    c.free(cross_x, cross_x + cross_width, -4.0, 4.0)
    return c.grid()


def sensing_room() -> OccupancyGrid:
    """A 9 m x 5 m empty room (walls only): the 2-D map of the 3-D sensing scenarios
    (table_crossing, low_step), whose table and kerb are ``objects3d`` (issue 20)."""
    c = _Canvas(-0.5, 8.5, -2.5, 2.5)
    c.free(-0.35, 8.35, -2.35, 2.35)
    return c.grid()


# --------------------------------------------------------------------------------------------
# Parametric worlds for the public suite


def doorway(width: float = 0.9, wall: float = WALL, room: tuple[float, float] = (4.0, 4.0)
            ) -> OccupancyGrid:
    """Two rooms (each ``room`` = (length, height) m) joined by a door of ``width`` in a wall at x=0.

    The door is centred on y = 0; the left room spans x in [-length, 0], the right one
    [wall, wall + length].
    """
    length, height = room
    c = _Canvas(-length - 0.5, length + wall + 0.5, -height / 2 - 0.5, height / 2 + 0.5)
    c.free(-length, 0.0, -height / 2, height / 2)
    c.free(wall, wall + length, -height / 2, height / 2)
    c.free(0.0, wall, -width / 2, width / 2)
    return c.grid()


def corridor(length: float = 8.0, width: float = 1.5, bend_length: float = 0.0,
             room: float = 2.0) -> OccupancyGrid:
    """A corridor of ``width`` from a ``room`` x ``room`` square at x in [-room, 0] eastwards.

    With ``bend_length`` > 0 the corridor turns 90 degrees left at x = ``length`` and runs
    ``bend_length`` m north into a second square room.
    """
    hw = width / 2
    if bend_length <= 0:
        c = _Canvas(-room - 0.5, length + room + 0.5, -room / 2 - 0.5, room / 2 + 0.5)
        c.free(-room, 0.0, -room / 2, room / 2)
        c.free(0.0, length, -hw, hw)
        c.free(length, length + room, -room / 2, room / 2)
        return c.grid()
    top = hw + bend_length
    c = _Canvas(-room - 0.5, length + hw + room / 2 + 0.5, -room / 2 - 0.5, top + room + 0.5)
    c.free(-room, 0.0, -room / 2, room / 2)
    c.free(0.0, length + hw, -hw, hw)
    c.free(length - hw, length + hw, -hw, top)
    c.free(length - room / 2, length + room / 2, top, top + room)
    return c.grid()


def cluttered_office(seed: int, size: tuple[float, float] = (10.0, 7.0), n_desks: int = 10,
                     n_pillars: int = 6, keep_clear: tuple[tuple[float, float], ...] = (),
                     clear_radius: float = 1.0, gap: float = 1.2) -> OccupancyGrid:
    """An open-plan office: a ``size`` room (x in [0, w], y in [0, h]) with random desks and pillars.

    Desks are 0.8-1.6 x 0.6-0.8 m boxes, pillars 0.15-0.25 m discs, all seeded by ``seed``; none is
    placed within ``clear_radius`` of a ``keep_clear`` point (start/goal candidates) nor within
    ``gap`` of another obstacle's bounding box; half the desks are pushed against a wall, the
    rest keep ``gap`` from the walls, so every passage is at least ``gap`` wide (the suite
    generator still checks feasibility).
    """
    rng = np.random.default_rng(seed)
    w, h = size
    c = _Canvas(-0.5, w + 0.5, -0.5, h + 0.5)
    c.free(0.0, w, 0.0, h)
    placed: list[tuple[float, float, float, float]] = []  # x0, x1, y0, y1 (bounding boxes)

    def ok(b: tuple[float, float, float, float]) -> bool:
        x0, x1, y0, y1 = b
        # Against a wall (a desk pushed to it) or at least ``gap`` from it.
        for lo, hi, size in ((x0, x1, w), (y0, y1, h)):
            if lo < -1e-9 or hi > size + 1e-9 or 1e-9 < lo < gap or 1e-9 < size - hi < gap:
                return False
        for px, py in keep_clear:
            dx = max(x0 - px, 0.0, px - x1)
            dy = max(y0 - py, 0.0, py - y1)
            if np.hypot(dx, dy) < clear_radius:
                return False
        return all(
            not (x0 < q1 + gap and q0 - gap < x1 and y0 < r1 + gap and r0 - gap < y1)
            for q0, q1, r0, r1 in placed
        )

    for _ in range(n_desks):
        for _attempt in range(50):
            dw, dh = rng.uniform(0.8, 1.6), rng.uniform(0.6, 0.8)
            if rng.random() < 0.5:
                dw, dh = dh, dw
            x, y = rng.uniform(0.0, w), rng.uniform(0.0, h)
            if rng.random() < 0.5:  # pushed against the nearest wall, as desks often are
                dists = (x, w - x, y, h - y)
                side = int(np.argmin(dists))
                x = (dw / 2, w - dw / 2, x, x)[side]
                y = (y, y, dh / 2, h - dh / 2)[side]
            b = (x - dw / 2, x + dw / 2, y - dh / 2, y + dh / 2)
            if ok(b):
                placed.append(b)
                c.box(*b)
                break
    for _ in range(n_pillars):
        for _attempt in range(50):
            r = rng.uniform(0.15, 0.25)
            x, y = rng.uniform(0.0, w), rng.uniform(0.0, h)
            b = (x - r, x + r, y - r, y + r)
            if ok(b):
                placed.append(b)
                c.disc(x, y, r)
                break
    return c.grid()


# --------------------------------------------------------------------------------------------
# Feasibility tools (numpy; used by tests and experiments/make_suite.py)


def _bounds(robot: WheelchairParams | None) -> tuple[float, float, float]:
    """(x_min, x_max, half_width) of the padded footprint rectangle."""
    corners = footprint_corners(robot or WheelchairParams())
    return float(corners[0, 0]), float(corners[1, 0]), float(corners[2, 1])


def _obstacle_mask(grid: OccupancyGrid, unknown_is_obstacle: bool = True) -> np.ndarray:
    return grid.occupied_mask(50, unknown_is_occupied=unknown_is_obstacle)


def footprint_clearance(grid: OccupancyGrid, pose, robot: WheelchairParams | None = None,
                        unknown_is_obstacle: bool = True, search: float = 2.0) -> float:
    """Distance [m] from the footprint rectangle at ``pose`` to the nearest obstacle cell.

    Obstacle cells are squares; the distance is between the rectangle and each square's boundary
    (sampled every res/8), capped at ``search``: min(clearance, search). Overlap gives 0.0 (no
    penetration depth). Cells outside the grid count as obstacles.
    """
    x, y, th = (float(v) for v in pose)
    x_min, x_max, half_width = _bounds(robot)
    occ = _obstacle_mask(grid, unknown_is_obstacle)
    geom = grid.geometry
    res = geom.resolution
    r0, c0 = geom.world_to_cell(np.array([x, y]))
    reach = search + float(np.hypot(max(abs(x_min), abs(x_max)), half_width))
    n = int(np.ceil(reach / res)) + 1  # every cell within ``search`` of the rectangle
    rows = np.arange(r0 - n, r0 + n + 1)
    cols = np.arange(c0 - n, c0 + n + 1)
    rr, cc = np.meshgrid(rows, cols, indexing="ij")
    inside = (rr >= 0) & (rr < occ.shape[0]) & (cc >= 0) & (cc < occ.shape[1])
    blocked = np.ones(rr.shape, bool)
    blocked[inside] = occ[rr[inside], cc[inside]]
    if not blocked.any():
        return float(search)
    rc = np.stack([rr[blocked], cc[blocked]], axis=-1)
    centres = geom.cell_to_world(rc)
    # Sample each obstacle square's boundary finely and take the rectangle distance: exact up to
    # res/8 (squares are small against the rectangle).
    offs = (np.arange(9) / 8.0 - 0.5) * res
    edge = np.concatenate([
        np.stack([offs, np.full(9, -res / 2)], -1), np.stack([offs, np.full(9, res / 2)], -1),
        np.stack([np.full(9, -res / 2), offs], -1), np.stack([np.full(9, res / 2), offs], -1),
    ])
    pts = (centres[:, None, :] + edge[None, :, :]).reshape(-1, 2)
    cth, sth = np.cos(th), np.sin(th)
    dx, dy = pts[:, 0] - x, pts[:, 1] - y
    bx, by = cth * dx + sth * dy, -sth * dx + cth * dy
    ex = np.maximum(np.maximum(x_min - bx, bx - x_max), 0.0)
    ey = np.maximum(np.abs(by) - half_width, 0.0)
    d = np.hypot(ex, ey)
    # A square wholly containing part of the rectangle (none of its boundary inside) still
    # overlaps when its centre lies inside the rectangle.
    cdx, cdy = centres[:, 0] - x, centres[:, 1] - y
    cbx, cby = cth * cdx + sth * cdy, -sth * cdx + cth * cdy
    centre_in = (cbx >= x_min) & (cbx <= x_max) & (
        np.abs(cby) <= half_width)
    if centre_in.any():
        return 0.0
    return float(min(d.min(), search))


def _footprint_kernel(theta0: float, theta1: float, res: float, robot: WheelchairParams,
                      margin: float, n_sub: int = 8) -> tuple[np.ndarray, int]:
    """Boolean kernel of the cells the footprint (+margin) covers over headings [theta0, theta1].

    Centred on the rear-axle cell; returns (kernel (2h+1, 2h+1), h). Cell squares are tested by
    their distance to the rectangle, so a cell counts when any part of it is within ``margin``.
    """
    x_min, x_max, half_width = _bounds(robot)
    reach = circumscribed_radius(robot) + margin + res
    h = int(np.ceil(reach / res))
    ax = np.arange(-h, h + 1) * res
    gx, gy = np.meshgrid(ax, ax, indexing="xy")  # rows = y offsets, cols = x offsets
    kernel = np.zeros(gx.shape, bool)
    half_diag = res / np.sqrt(2.0)
    for th in np.linspace(theta0, theta1, n_sub):
        c, s = np.cos(th), np.sin(th)
        bx, by = c * gx + s * gy, -s * gx + c * gy
        ex = np.maximum(np.maximum(x_min - bx, bx - x_max), 0.0)
        ey = np.maximum(np.abs(by) - half_width, 0.0)
        kernel |= np.hypot(ex, ey) <= margin + half_diag
    return kernel, h


def coarsen(grid: OccupancyGrid, min_resolution: float = RESOLUTION) -> OccupancyGrid:
    """Max-pool a fine grid to a resolution >= ``min_resolution`` (obstacles and unknown grow)."""
    f = int(np.ceil(min_resolution / grid.resolution - 1e-9))
    if f <= 1:
        return grid
    occ = _obstacle_mask(grid, True)
    h, w = occ.shape
    hp, wp = -(-h // f) * f, -(-w // f) * f
    padded = np.ones((hp, wp), bool)
    padded[:h, :w] = occ
    pooled = padded.reshape(hp // f, f, wp // f, f).any(axis=(1, 3))
    data = np.where(pooled, OCCUPIED, FREE).astype(np.int8)
    return OccupancyGrid(data, grid.resolution * f, grid.origin)


@dataclass(frozen=True)
class ConfigSpace:
    """Free configurations of the footprint on a grid: ``free[k, r, c]`` with the rear axle at cell
    (r, c) and heading ``headings[k]``; ``labels`` are connected components (0 = not free)."""

    grid: OccupancyGrid
    headings: np.ndarray
    free: np.ndarray
    labels: np.ndarray

    def index(self, pose) -> tuple[int, int, int]:
        x, y, th = (float(v) for v in pose)
        r, c = self.grid.world_to_cell(np.array([x, y]))
        k = int(np.round((th % (2 * np.pi)) / (2 * np.pi) * len(self.headings))) % len(
            self.headings)
        return k, int(r), int(c)

    def label(self, pose) -> int:
        k, r, c = self.index(pose)
        if not (0 <= r < self.free.shape[1] and 0 <= c < self.free.shape[2]):
            return 0
        return int(self.labels[k, r, c])

    def connected(self, a, b) -> bool:
        la = self.label(a)
        return la > 0 and la == self.label(b)


def config_space_components(grid: OccupancyGrid, n_headings: int = 72,
                            robot: WheelchairParams | None = None, margin: float = 0.05,
                            min_resolution: float = RESOLUTION) -> ConfigSpace:
    """Connected components of the footprint's free configuration space (x, y, theta).

    Heading slice k is free where the footprint, swept over [theta_k - d/2, theta_k + d/2]
    (d = 2 pi / n_headings) and grown by ``margin``, touches no obstacle or unknown cell; so
    rotating between neighbouring slices and translating by one cell (< margin) inside a slice
    are collision-free. Components use full 3-D neighbourhoods with the heading axis periodic.
    A unicycle that may reverse is small-time controllable, so any path in a component can be
    driven (Laumond); a goal in another component than the start is infeasible.
    """
    robot = robot or WheelchairParams()
    g = coarsen(grid, min_resolution)
    occ = _obstacle_mask(g, True).astype(np.float32)
    d = 2 * np.pi / n_headings
    headings = np.arange(n_headings) * d
    free = np.zeros((n_headings,) + occ.shape, bool)
    for k, th in enumerate(headings):
        kernel, h = _footprint_kernel(th - d / 2, th + d / 2, g.resolution, robot, margin)
        # Correlate: cell (r, c) collides if any kernel offset (dr, dc) hits an obstacle at
        # (r + dr, c + dc); convolution with the flipped kernel. Outside counts as obstacle.
        padded = np.pad(occ, h, constant_values=1.0)
        hits = signal.fftconvolve(padded, kernel[::-1, ::-1].astype(np.float32), mode="valid")
        free[k] = hits < 0.5
    structure = np.ones((3, 3, 3), bool)
    labels, n = ndimage.label(free, structure=structure)
    if n > 0 and n_headings > 1:
        # Periodic heading axis: merge labels touching across slice n-1 <-> slice 0.
        parent = np.arange(n + 1)

        def find(i: int) -> int:
            while parent[i] != i:
                parent[i] = parent[parent[i]]
                i = parent[i]
            return i

        last, first = labels[-1], labels[0]
        h, w = first.shape
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                a = last[max(dr, 0):h + min(dr, 0), max(dc, 0):w + min(dc, 0)]
                b = first[max(-dr, 0):h + min(-dr, 0), max(-dc, 0):w + min(-dc, 0)]
                m = (a > 0) & (b > 0)
                pairs = np.unique(np.stack([a[m], b[m]], -1), axis=0) if m.any() else []
                for la, lb in pairs:
                    ra, rb = find(int(la)), find(int(lb))
                    if ra != rb:
                        parent[max(ra, rb)] = min(ra, rb)
        roots = np.array([find(i) for i in range(n + 1)])
        labels = roots[labels]
    return ConfigSpace(g, headings, free, labels)


# --------------------------------------------------------------------------------------------
# The committed worlds (configs/worlds/NAME.yaml + NAME.pgm, written by experiments/make_worlds.py)

OFFICE_SIZE = (10.0, 7.0)
OFFICE_START = (1.0, 1.0, 0.0)
OFFICE_GOAL = (8.8, 5.8, 0.0)
OFFICE_SEEDS = (1, 2, 3)


def generated_worlds() -> dict[str, OccupancyGrid]:
    """Every committed world by file name (without extension), built from its function."""
    keep = (OFFICE_START[:2], OFFICE_GOAL[:2])
    worlds = {
        "paper_corridor": paper_corridor(),
        "lab_loop": lab_loop()[0],
        "crossing_corridor": crossing_corridor(),
        "doorway_085": doorway(0.85),
        "doorway_090": doorway(0.90),
        "doorway_100": doorway(1.00),
        "corridor_straight": corridor(8.0, 1.2),
        "corridor_bend": corridor(8.0, 1.5, bend_length=4.0),
        "sensing_room": sensing_room(),
    }
    for seed in OFFICE_SEEDS:
        worlds[f"office_{seed}"] = cluttered_office(seed, OFFICE_SIZE, keep_clear=keep)
    return worlds


# Start/goal poses of the generated suite worlds (experiments/make_suite.py; all checked feasible
# and >= 0.2 m covering-circle clearance, so the MPC's 0.15 m obstacle margin allows arriving).
SUITE_POSES: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "corridor_straight": ((-1.0, 0.0, 0.0), (8.85, 0.0, 0.0)),
    "corridor_bend": ((-1.0, 0.0, 0.0), (8.0, 5.6, float(np.pi / 2))),
    "doorway_085": ((-2.5, -0.3, 0.0), (2.5, 0.3, 0.0)),
    "doorway_090": ((-2.5, 0.5, -0.2), (2.5, -0.4, 0.0)),
    "doorway_100": ((-2.5, 0.0, 0.0), (2.8, 0.8, float(np.pi / 2))),
    **{f"office_{s}": (OFFICE_START, OFFICE_GOAL) for s in OFFICE_SEEDS},
}


def circle_clearance(grid: OccupancyGrid, pose, robot: WheelchairParams | None = None,
                     distance: np.ndarray | None = None) -> float:
    """Smallest clearance [m] of the footprint's covering circles (the MPC's obstacle model).

    ``distance``: optional precomputed :func:`obstacle_distance` of ``grid`` (reuse it for many
    poses on one map).
    """
    from jaxwheel.robot.footprint import footprint_circles

    robot = robot or WheelchairParams()
    if distance is None:
        distance = obstacle_distance(grid)
    centres, radius = footprint_circles(robot)
    x, y, th = (float(v) for v in pose)
    c, s = np.cos(th), np.sin(th)
    world = np.stack([x + c * centres[:, 0] - s * centres[:, 1],
                      y + s * centres[:, 0] + c * centres[:, 1]], -1)
    rc = grid.world_to_cell(world)
    inside = grid.geometry.in_bounds(rc)
    if not inside.all():
        return 0.0
    return float(np.min(distance[rc[:, 0], rc[:, 1]]) - radius)


def obstacle_distance(grid: OccupancyGrid) -> np.ndarray:
    """Per cell: distance [m] from its centre to the nearest obstacle (or unknown) cell's edge."""
    occ = _obstacle_mask(grid, True)
    if not occ.any():
        return np.full(occ.shape, np.inf)
    return np.maximum(ndimage.distance_transform_edt(~occ) - 0.5, 0.0) * grid.resolution
