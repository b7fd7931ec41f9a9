"""Trajectory CSV and JSON with numpy-safe encoding (NaN/inf -> null, arrays -> lists)."""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np

from jaxwheel.errors import JaxwheelError

TRAJECTORY_COLUMNS = ("t", "x", "y", "theta", "v_cmd", "w_cmd", "v", "w")


class RecordError(JaxwheelError):
    """Arrays of a trajectory do not line up, or a file cannot be written."""


def to_jsonable(value: Any) -> Any:
    """Plain-Python copy of ``value``: numpy scalars/arrays, dataclasses, tuples, paths; non-finite
    floats become None (strict JSON has no NaN)."""
    if is_dataclass(value) and not isinstance(value, type):
        to_dict = getattr(value, "to_dict", None)
        return to_jsonable(to_dict() if callable(to_dict) else asdict(value))
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, list | tuple | set):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    return value


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_atomic(path: str | os.PathLike, text: str, durable: bool = True) -> Path:
    """``text`` to ``path`` through a temp file in the same directory and a rename (a reader,
    or a kill at any moment, sees the old file or the new one, never half of one). ``durable``
    also fsyncs the file and its directory (a power cut keeps it: the bridge's records)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w", encoding="utf8") as f:
        f.write(text)
        if durable:
            f.flush()
            os.fsync(f.fileno())
    os.replace(tmp, path)
    if durable:
        _fsync_dir(path.parent)
    return path


def write_json(path: str | os.PathLike, value: Any, indent: int = 2,
               durable: bool = False) -> Path:
    """The package's one JSON writer: ``value`` as strict JSON (:func:`to_jsonable`: NaN and
    inf become null), atomically (:func:`write_atomic`); creates parent folders."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(to_jsonable(value), indent=indent, allow_nan=False)
    return write_atomic(path, text + "\n", durable)


def read_json(path: str | os.PathLike) -> Any:
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise RecordError(f"{path}: file not found") from None
    except json.JSONDecodeError as exc:
        raise RecordError(f"{path}: invalid JSON at line {exc.lineno}: {exc.msg}") from None


def write_trajectory_csv(path: str | os.PathLike, t, poses=None, commands=None, velocities=None,
                         extra: Mapping[str, Sequence] | None = None) -> Path:
    """One row per step: t, x, y, theta, v_cmd, w_cmd, v, w (+ ``extra`` columns).

    ``commands`` and ``velocities`` are (T, 2) or None (empty cells); ``extra`` maps a column
    name to T values (numbers or strings, e.g. the controller status). Passing an
    ``EpisodeRecord`` as ``t`` (and nothing else) writes :func:`write_record_csv`.
    """
    if hasattr(t, "pose_true") and poses is None:
        return write_record_csv(path, t)
    t = np.asarray(t, float).reshape(-1)
    n = t.shape[0]
    poses = np.asarray(poses, float).reshape(-1, 3)

    def col2(a, name):
        if a is None:
            return np.full((n, 2), np.nan)
        a = np.asarray(a, float).reshape(-1, 2)
        if a.shape[0] != n:
            raise RecordError(f"{path}: {name} has {a.shape[0]} rows, t has {n}")
        return a

    if poses.shape[0] != n:
        raise RecordError(f"{path}: poses has {poses.shape[0]} rows, t has {n}")
    cmd, vel = col2(commands, "commands"), col2(velocities, "velocities")
    extra = dict(extra or {})
    for name, values in extra.items():
        if len(values) != n:
            raise RecordError(f"{path}: column {name!r} has {len(values)} values, t has {n}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)

    def fmt(x: Any) -> str:
        if isinstance(x, float | np.floating):
            return "" if not math.isfinite(float(x)) else repr(float(x))
        return str(x)

    with open(path, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(list(TRAJECTORY_COLUMNS) + list(extra))
        for k in range(n):
            row = [t[k], *poses[k], *cmd[k], *vel[k]] + [extra[c][k] for c in extra]
            writer.writerow([fmt(x) for x in row])
    return path


def read_trajectory_csv(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Columns of a trajectory CSV: numeric columns as float arrays (empty -> NaN), others str."""
    path = Path(path)
    if not path.is_file():
        raise RecordError(f"{path}: file not found")
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        raise RecordError(f"{path}: empty CSV")
    header, body = rows[0], rows[1:]
    out: dict[str, np.ndarray] = {}
    for j, name in enumerate(header):
        values = [r[j] for r in body]
        try:
            out[name] = np.array([float(v) if v != "" else np.nan for v in values])
        except ValueError:
            out[name] = np.array(values, dtype=str)
    return out


def write_record_csv(path: str | os.PathLike, record) -> Path:
    """Adapter: the trajectory CSV of a ``jaxwheel.sim.record.EpisodeRecord`` (true pose,
    commands, true velocities, plus the estimate, status, goal index, clearance, solve time)."""
    est = np.asarray(record.pose_est, float).reshape(-1, 3)
    return write_trajectory_csv(
        path, record.t, record.pose_true, record.command, record.velocity_true,
        extra={"x_est": est[:, 0], "y_est": est[:, 1], "theta_est": est[:, 2],
               "status": list(record.status), "goal_index": np.asarray(record.goal_index).tolist(),
               "clearance": np.asarray(record.clearance, float),
               "solve_ms": np.asarray(record.solve_ms, float)})
