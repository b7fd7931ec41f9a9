"""Trajectory CSV and numpy-safe JSON."""

from __future__ import annotations

import json

import numpy as np
import pytest

from jaxwheel.io import (
    RecordError,
    read_json,
    read_trajectory_csv,
    to_jsonable,
    write_json,
    write_trajectory_csv,
)
from jaxwheel.sim.record import EpisodeSummary


def test_json_encodes_numpy_and_non_finite(tmp_path):
    value = {"a": np.float32(1.5), "b": np.arange(3), "c": float("nan"), "d": (np.int64(2), np.inf),
             "e": EpisodeSummary(name="x", seed=1, controller="mpc", outcome="reached"),
             "f": np.bool_(True)}
    path = write_json(tmp_path / "sub" / "out.json", value)
    text = path.read_text()
    assert "NaN" not in text and "Infinity" not in text
    back = json.loads(text)
    assert back["a"] == 1.5 and back["b"] == [0, 1, 2] and back["c"] is None
    assert back["d"] == [2, None] and back["f"] is True
    assert back["e"]["outcome"] == "reached" and back["e"]["min_clearance_m"] is None
    assert read_json(path) == back
    assert to_jsonable(np.array([[1.0, np.nan]])) == [[1.0, None]]


@pytest.mark.parametrize("durable", [False, True])
def test_json_write_replaces_whole_files_and_leaves_no_temp(tmp_path, durable):
    """A reader sees the old file or the new one: the text goes to a temp file, then a rename."""
    path = tmp_path / "stats.json"
    write_json(path, {"rate": float("nan")}, durable=durable)
    write_json(path, {"rate": 20.0}, durable=durable)
    assert json.loads(path.read_text()) == {"rate": 20.0}
    assert [p.name for p in tmp_path.iterdir()] == ["stats.json"]


def test_read_json_errors(tmp_path):
    with pytest.raises(RecordError, match="not found"):
        read_json(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    with pytest.raises(RecordError, match="invalid JSON"):
        read_json(bad)


def test_trajectory_csv_round_trip(tmp_path):
    t = np.arange(5) * 0.1
    poses = np.random.default_rng(0).normal(size=(5, 3))
    cmd = np.stack([np.linspace(0, 0.4, 5), np.full(5, -0.1)], -1)
    path = write_trajectory_csv(tmp_path / "traj.csv", t, poses, cmd, None,
                                extra={"status": ["ok"] * 4 + ["arrived"]})
    cols = read_trajectory_csv(path)
    assert list(cols)[:8] == ["t", "x", "y", "theta", "v_cmd", "w_cmd", "v", "w"]
    np.testing.assert_array_equal(cols["x"], poses[:, 0])  # repr() keeps full precision
    np.testing.assert_array_equal(cols["w_cmd"], cmd[:, 1])
    assert np.all(np.isnan(cols["v"]))
    assert cols["status"].tolist() == ["ok"] * 4 + ["arrived"]
    with pytest.raises(RecordError, match="poses"):
        write_trajectory_csv(tmp_path / "bad.csv", t, poses[:3])


def test_record_csv(tmp_path, record):
    path = write_trajectory_csv(tmp_path / "traj.csv", record)
    cols = read_trajectory_csv(path)
    np.testing.assert_array_equal(cols["t"], record.t)
    np.testing.assert_array_equal(cols["theta"], record.pose_true[:, 2])
    np.testing.assert_array_equal(cols["x_est"], record.pose_est[:, 0])
    np.testing.assert_array_equal(cols["v"], record.velocity_true[:, 0])
    assert cols["status"][-1] == "arrived"
