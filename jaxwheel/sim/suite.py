"""Suite files: a JSON list of episodes for ``experiments/evaluate.py``.

Each entry::

    {"name": "depot_03", "map": "maps/depot.yaml", "start": [x, y, theta], "goal": [x, y, theta],
     "goals": [[x, y, theta], ...],                       # optional goal sequence (replaces goal)
     "goal_tolerance": {"position_m": 1.0, "heading_rad": null},   # optional (BARN)
     "time_limit_s": 100,                                  # optional
     "expected_outcome": "safe_stop",                      # optional: what a correct run ends
                                                           # with (an infeasible passage)
     "objects3d": [{"type": "box", "center": [x, y], "size": [sx, sy], "yaw": a,
                    "z": [z_min, z_max]}, ...]}           # optional: jaxwheel.sim.objects3d

``map`` is absolute or relative to the suite file. A file may also be an object
``{"episodes": [...], "goal_tolerance": ..., "time_limit_s": ...}`` whose top-level rules apply to
every episode that does not set its own. Problems with one entry (a missing field, a NaN) do not
stop the others: :func:`load_suite` returns each entry's error message instead of raising, so the
evaluator records an ``error`` episode and goes on.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from jaxwheel.errors import ConfigError, JaxwheelError


class SuiteError(JaxwheelError):
    """The suite file as a whole is unusable (missing, not JSON, not a list)."""


@dataclass
class EpisodeSpec:
    """One episode to run; ``error`` is set (and the rest may be partial) when the entry is bad."""

    name: str
    map_path: str | None
    start: np.ndarray | None
    goals: np.ndarray | None  # (G, 3)
    goal_tolerance: dict[str, Any] = field(default_factory=dict)  # overrides of sim.goal_tolerance
    time_limit_s: float | None = None
    expected_outcome: str | None = None  # "reached" / "safe_stop"; None: reached, not scored
    objects3d: tuple = ()  # jaxwheel.sim.objects3d.Object3D: 3-D objects beyond the map
    error: str = ""


def parse_pose(value: Any, where: str) -> np.ndarray:
    """A finite [x, y, theta] as a float array, or ConfigError naming ``where``."""
    if isinstance(value, str | bytes) or not hasattr(value, "__len__") or len(value) != 3:
        raise ConfigError(f"{where}: must be [x, y, theta], got {value!r}")
    try:
        pose = np.array([float(v) for v in value], dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: must be three numbers [x, y, theta], got {value!r}") from None
    if not np.all(np.isfinite(pose)):
        raise ConfigError(f"{where}: must be finite, got {pose.tolist()}")
    return pose


def parse_goals(goal: Any, goals: Any, where: str) -> np.ndarray:
    """Goal sequence (G, 3) from ``goals`` if given and non-empty, else from ``goal``."""
    if goals is not None and (isinstance(goals, str | bytes | dict) or not hasattr(goals, "__len__")):
        raise ConfigError(f"{where}goals: must be a list of [x, y, theta] poses, got {goals!r}")
    if goals is not None and len(goals) > 0:
        return np.stack([parse_pose(g, f"{where}goals[{i}]") for i, g in enumerate(goals)])
    if goal is None:
        raise ConfigError(f"{where}goal: missing (give goal: [x, y, theta] or a goals list)")
    return parse_pose(goal, f"{where}goal")[None]


def _tolerance(value: Any, where: str) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ConfigError(f"{where}goal_tolerance: must be an object, got {value!r}")
    allowed = {"position_m", "heading_rad", "speed_mps", "hold_s"}
    unknown = set(value) - allowed
    if unknown:
        raise ConfigError(f"{where}goal_tolerance: unknown keys {sorted(unknown)}; allowed {sorted(allowed)}")
    out = {}
    for key, v in value.items():
        if v is None and key in ("heading_rad", "speed_mps"):
            out[key] = None
            continue
        if not isinstance(v, int | float) or isinstance(v, bool) or not math.isfinite(v) or v < 0:
            raise ConfigError(f"{where}goal_tolerance.{key}: must be a number >= 0, got {v!r}")
        out[key] = float(v)
    return out


def _time_limit(value: Any, where: str) -> float | None:
    if value is None:
        return None
    if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value) or value <= 0:
        raise ConfigError(f"{where}time_limit_s: must be a number > 0, got {value!r}")
    return float(value)


EXPECTED_OUTCOMES = ("reached", "safe_stop")


def _expected(value: Any, where: str) -> str | None:
    if value is None or value in EXPECTED_OUTCOMES:
        return value
    raise ConfigError(f"{where}expected_outcome: must be one of {list(EXPECTED_OUTCOMES)} or "
                      f"null, got {value!r}")


def resolve_map_path(path: str, base_dir: str | os.PathLike) -> str:
    p = Path(os.path.expanduser(path))
    if not p.is_absolute():
        p = Path(base_dir) / p
    return str(p.resolve())


def parse_entry(
    entry: Any, index: int, base_dir: Path, defaults: dict[str, Any] | None = None
) -> EpisodeSpec:
    defaults = defaults or {}
    name = f"episode_{index:03d}"
    if isinstance(entry, dict) and isinstance(entry.get("name"), str) and entry["name"]:
        name = entry["name"]
    where = f"suite[{index}] ({name}): "
    spec = EpisodeSpec(name=name, map_path=None, start=None, goals=None)
    try:
        if not isinstance(entry, dict):
            raise ConfigError(f"{where}must be an object with name, map, start, goal; got {entry!r}")
        map_value = entry.get("map")
        if not isinstance(map_value, str) or not map_value:
            raise ConfigError(f"{where}map: must be a map YAML path, got {map_value!r}")
        spec.map_path = resolve_map_path(map_value, base_dir)
        if "start" not in entry:
            raise ConfigError(f"{where}start: missing")
        spec.start = parse_pose(entry["start"], f"{where}start")
        spec.goals = parse_goals(entry.get("goal"), entry.get("goals"), where)
        tol = dict(_tolerance(defaults.get("goal_tolerance"), "suite: "))
        tol.update(_tolerance(entry.get("goal_tolerance"), where))
        spec.goal_tolerance = tol
        limit = entry.get("time_limit_s", defaults.get("time_limit_s"))
        spec.time_limit_s = _time_limit(limit, where)
        spec.expected_outcome = _expected(entry.get("expected_outcome"), where)
        from jaxwheel.sim.objects3d import parse_objects3d

        spec.objects3d = parse_objects3d(entry.get("objects3d"), where)
    except JaxwheelError as exc:
        spec.error = str(exc)
    return spec


def load_suite(path: str | os.PathLike) -> list[EpisodeSpec]:
    """Parse a suite file; raises SuiteError only if the file itself is unusable."""
    p = Path(os.path.expanduser(str(path)))
    if not p.is_file():
        raise SuiteError(f"suite: file not found: {p}")
    try:
        doc = json.loads(p.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SuiteError(f"suite: {p} is not valid JSON ({exc})") from None
    defaults: dict[str, Any] = {}
    if isinstance(doc, dict):
        defaults = {k: doc[k] for k in ("goal_tolerance", "time_limit_s") if k in doc}
        doc = doc.get("episodes")
    if not isinstance(doc, list) or not doc:
        raise SuiteError(f"suite: {p} must hold a non-empty JSON list of episodes")
    base = p.resolve().parent
    return [parse_entry(e, i, base, defaults) for i, e in enumerate(doc)]
