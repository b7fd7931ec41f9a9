"""3-D objects of a world beyond its 2-D map (issue 20): table tops, kerbs, shelves.

A scenario or suite entry may list ``objects3d``; the map's occupied cells stay full-height
walls. Each entry is, exactly::

    {type: box, center: [x, y], size: [sx, sy], yaw: a, z: [z_min, z_max]}
    {type: cylinder, center: [x, y], radius: r, z: [z_min, z_max]}

(``yaw`` may be left out: 0). The robot is not told about them: the simulated RS-Helios
(:mod:`jaxwheel.sim.helios`) sees them, the planar LiDAR sees the slice of them its scan plane
cuts, and the collision check (:class:`BodyCollision`) tests the chair's 3-D body, its footprint
split into sections along x each with its own height (``sim.body``), against them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from jaxwheel.errors import ConfigError

OBJECT_TYPES = ("box", "cylinder")
_KEYS = {"box": {"type", "center", "size", "yaw", "z"}, "cylinder": {"type", "center", "radius", "z"}}


@dataclass(frozen=True)
class Object3D:
    """One object: a yawed box or an upright cylinder spanning heights z[0]..z[1] (m)."""

    type: str
    center: tuple[float, float]
    z: tuple[float, float]
    size: tuple[float, float] = (0.0, 0.0)  # box: full lengths along its own x, y
    yaw: float = 0.0  # box: rad
    radius: float = 0.0  # cylinder

    def as_dict(self) -> dict[str, Any]:
        if self.type == "box":
            return {"type": "box", "center": list(self.center), "size": list(self.size),
                    "yaw": self.yaw, "z": list(self.z)}
        return {"type": "cylinder", "center": list(self.center), "radius": self.radius,
                "z": list(self.z)}

    def outline(self) -> np.ndarray:
        """Box: its 4 corners (4, 2) counter-clockwise; cylinder: its centre (1, 2)."""
        cx, cy = self.center
        if self.type == "cylinder":
            return np.array([[cx, cy]])
        hx, hy = 0.5 * self.size[0], 0.5 * self.size[1]
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        return local @ np.array([[c, s], [-s, c]]) + np.array([cx, cy])


def _numbers(value: Any, n: int, what: str) -> tuple[float, ...]:
    if isinstance(value, str | bytes | dict) or not hasattr(value, "__len__") or len(value) != n:
        raise ConfigError(f"{what}: must be a list of {n} numbers, got {value!r}")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ConfigError(f"{what}: must be {n} finite numbers, got {list(value)!r}")
        out.append(float(v))
    return tuple(out)


def parse_object3d(entry: Any, where: str) -> Object3D:
    """One ``objects3d`` entry, or ConfigError starting with ``where`` (scenario and entry)."""
    if not isinstance(entry, dict):
        raise ConfigError(f"{where}: must be a mapping with type box or cylinder, got {entry!r}")
    kind = entry.get("type")
    if kind not in OBJECT_TYPES:
        raise ConfigError(f"{where}: type must be one of {list(OBJECT_TYPES)}, got {kind!r}")
    unknown = set(entry) - _KEYS[kind]
    if unknown:
        raise ConfigError(f"{where}: unknown keys {sorted(unknown)} for a {kind} "
                          f"(allowed {sorted(_KEYS[kind])})")
    for key in _KEYS[kind] - {"yaw"}:
        if key not in entry:
            raise ConfigError(f"{where}: {key} missing for a {kind}")
    center = _numbers(entry["center"], 2, f"{where}: center")
    z = _numbers(entry["z"], 2, f"{where}: z")
    if z[0] > z[1]:
        raise ConfigError(f"{where}: z must be [z_min, z_max] with z_min <= z_max, got {list(z)}")
    if z[1] <= 0:
        raise ConfigError(f"{where}: z_max must be above the floor (> 0 m), got {z[1]}")
    if kind == "cylinder":
        radius = _numbers([entry["radius"]], 1, f"{where}: radius")[0]
        if radius <= 0:
            raise ConfigError(f"{where}: radius must be > 0 m, got {radius}")
        return Object3D("cylinder", center, z, radius=radius)
    size = _numbers(entry["size"], 2, f"{where}: size")
    if min(size) <= 0:
        raise ConfigError(f"{where}: size must be two lengths > 0 m, got {list(size)}")
    yaw = _numbers([entry.get("yaw", 0.0)], 1, f"{where}: yaw")[0]
    return Object3D("box", center, z, size=size, yaw=yaw)


def parse_objects3d(value: Any, where: str) -> tuple[Object3D, ...]:
    """The ``objects3d`` list (None or [] = none); errors name ``where`` and the entry's index,
    e.g. ``scenario table_crossing: objects3d[2]: type must be ...``."""
    if value is None:
        return ()
    if isinstance(value, Object3D):
        return (value,)
    if isinstance(value, str | bytes | dict) or not hasattr(value, "__len__"):
        raise ConfigError(f"{where}objects3d: must be a list of box/cylinder entries, got {value!r}")
    out = []
    for i, entry in enumerate(value):
        if isinstance(entry, Object3D):
            out.append(entry)
            continue
        if hasattr(entry, "items") and not isinstance(entry, dict):  # an OmegaConf node
            entry = dict(entry.items())
            entry = {k: (list(v) if hasattr(v, "__len__") and not isinstance(v, str) else v)
                     for k, v in entry.items()}
        out.append(parse_object3d(entry, f"{where}objects3d[{i}]"))
    return tuple(out)


# ---------------------------------------------------------------------------- packed arrays
def pack_objects(objects: tuple[Object3D, ...]) -> tuple[np.ndarray, np.ndarray]:
    """(boxes (B, 8): cx, cy, cos yaw, sin yaw, half sx, half sy, z_min, z_max;
    cylinders (C, 5): cx, cy, radius, z_min, z_max), float64, for the ray caster."""
    boxes = [(o.center[0], o.center[1], math.cos(o.yaw), math.sin(o.yaw), 0.5 * o.size[0],
              0.5 * o.size[1], o.z[0], o.z[1]) for o in objects if o.type == "box"]
    cyls = [(o.center[0], o.center[1], o.radius, o.z[0], o.z[1])
            for o in objects if o.type == "cylinder"]
    return (np.asarray(boxes, np.float64).reshape(-1, 8),
            np.asarray(cyls, np.float64).reshape(-1, 5))


def slice_mask(objects: tuple[Object3D, ...], height: float, geometry) -> np.ndarray:
    """Cells (H, W) that an object the horizontal plane at ``height`` cuts overlaps: what a
    planar scan at that height sees of the objects (a 3 cm table leg marks its cell; a yawed
    box's cells are those within half a cell of it in its own axes, slightly generous at its
    corners)."""
    h, w = geometry.shape
    rows, cols = np.mgrid[0:h, 0:w]
    xy = geometry.cell_to_world(np.stack([rows.ravel(), cols.ravel()], axis=1))
    half = 0.5 * float(geometry.resolution)
    inside = np.zeros(h * w, bool)
    for o in objects:
        if not (o.z[0] <= height <= o.z[1]):
            continue
        d = xy - np.asarray(o.center)
        if o.type == "cylinder":  # the disc meets the cell's square (map axes)
            q = np.maximum(np.abs(d) - half, 0.0)
            inside |= np.hypot(q[:, 0], q[:, 1]) <= o.radius
            continue
        c, s = math.cos(o.yaw), math.sin(o.yaw)
        lx, ly = c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]
        inside |= (np.abs(lx) <= 0.5 * o.size[0] + half) & (np.abs(ly) <= 0.5 * o.size[1] + half)
    return inside.reshape(h, w)


# ---------------------------------------------------------------------------- chair body
@dataclass(frozen=True)
class BodySection:
    """Part of the chair's footprint: x in [x_min, x_max] (base_link), the full width, from the
    floor up to z_max."""

    x_min: float
    x_max: float
    z_max: float


def body_sections(profile: list[Any], robot: Any) -> tuple[BodySection, ...]:
    """``sim.body.sections`` ([[x_min, x_max, z_max], ...]) clipped to the robot's footprint."""
    out = []
    for x0, x1, z1 in profile:
        x0, x1 = max(float(x0), robot.footprint_x_min), min(float(x1), robot.footprint_x_max)
        if x1 > x0:
            out.append(BodySection(x0, x1, float(z1)))
    return tuple(out)


def _rect_world(pose, x0: float, x1: float, hw: float) -> np.ndarray:
    x, y, th = (float(v) for v in pose)
    c, s = math.cos(th), math.sin(th)
    local = np.array([[x0, -hw], [x1, -hw], [x1, hw], [x0, hw]])
    return local @ np.array([[c, s], [-s, c]]) + np.array([x, y])


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of points p (N, 2) to segment a-b."""
    ab = b - a
    t = np.clip(((p - a) @ ab) / max(float(ab @ ab), 1e-18), 0.0, 1.0)
    return np.hypot(*(p - a - t[:, None] * ab).T)


def _separated(pa: np.ndarray, pb: np.ndarray) -> bool:
    """Separating-axis test of two convex quadrilaterals."""
    for poly in (pa, pb):
        edges = np.roll(poly, -1, axis=0) - poly
        for e in edges:
            n = np.array([-e[1], e[0]])
            a, b = pa @ n, pb @ n
            if a.max() < b.min() or b.max() < a.min():
                return True
    return False


def polygon_distance(pa: np.ndarray, pb: np.ndarray) -> float:
    """Distance between two convex quadrilaterals (0 when they overlap)."""
    if not _separated(pa, pb):
        return 0.0
    d = np.inf
    for p, q in ((pa, pb), (pb, pa)):
        for i in range(len(q)):
            d = min(d, float(_segment_distance(p, q[i], q[(i + 1) % len(q)]).min()))
    return d


def rect_circle_distance(rect: np.ndarray, centre: np.ndarray, radius: float) -> float:
    """Distance from a rectangle (4, 2 corners, counter-clockwise) to a disc (0 if they meet)."""
    e0, e1 = rect[1] - rect[0], rect[3] - rect[0]
    d = centre - rect[0]
    u = np.clip(d @ e0 / (e0 @ e0), 0.0, 1.0)
    v = np.clip(d @ e1 / (e1 @ e1), 0.0, 1.0)
    nearest = rect[0] + u * e0 + v * e1
    return max(float(np.hypot(*(centre - nearest))) - radius, 0.0)


class BodyCollision:
    """The chair's 3-D body against the world's 3-D objects: a section touches an object when
    their height ranges overlap and their outlines meet. ``check(pose)`` -> (collides,
    clearance), the clearance over the height-overlapping pairs (inf when none)."""

    def __init__(self, objects: tuple[Object3D, ...], sections: tuple[BodySection, ...],
                 half_width: float):
        self.objects = tuple(objects)
        self.sections = tuple(sections)
        self.half_width = float(half_width)
        self._outlines = [o.outline() for o in self.objects]
        self.contact = ""

    def check(self, pose) -> tuple[bool, float]:
        clearance = np.inf
        self.contact = ""  # what touched what, for the outcome's message
        for sec in self.sections:
            rect = None
            for i, (o, outline) in enumerate(zip(self.objects, self._outlines, strict=True)):
                if o.z[0] >= sec.z_max or o.z[1] <= 0.0:
                    continue  # the object passes over (or under) this part of the chair
                if rect is None:
                    rect = _rect_world(pose, sec.x_min, sec.x_max, self.half_width)
                if o.type == "cylinder":
                    d = rect_circle_distance(rect, outline[0], o.radius)
                else:
                    d = polygon_distance(rect, outline)
                clearance = min(clearance, d)
                if d <= 0.0 and not self.contact:
                    self.contact = (f"objects3d[{i}] (a {o.type}, z {o.z[0]:g}-{o.z[1]:g} m) with "
                                    f"the body section x {sec.x_min:g}..{sec.x_max:g} m "
                                    f"(up to {sec.z_max:g} m)")
        return bool(clearance <= 0.0), float(clearance)


class CombinedCollision:
    """The 2-D map's checker (full-height walls) and the 3-D body check together: the
    interface of :class:`jaxwheel.sim.collision.CollisionChecker` (``check``, ``window_m``)."""

    def __init__(self, walls: Any, body: BodyCollision):
        self.walls = walls
        self.body = body
        self.window_m = walls.window_m
        self.contact = ""

    def __getattr__(self, name: str) -> Any:  # the rest of the walls checker's interface
        return getattr(self.walls, name)

    def check(self, pose) -> tuple[bool, float]:
        hit, clearance = self.walls.check(pose)
        hit3, clearance3 = self.body.check(pose)
        self.contact = "" if hit else self.body.contact
        return bool(hit or hit3), float(min(clearance, clearance3))
