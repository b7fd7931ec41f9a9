"""Path smoothing before the reference (jaxwheel.control.reference.smooth_path, issue 24)."""

import numpy as np
import pytest

from jaxwheel.angles import wrap
from jaxwheel.control.config import ReferenceConfig
from jaxwheel.control.reference import prepare_path, smooth_path
from jaxwheel.errors import ConfigError


def corner_path(angle=0.7, spacing=0.05):
    """Straight 2 m along x, then 2 m at ``angle``: the A* shape of a grid corner."""
    a = np.arange(0.0, 2.0, spacing)
    first = np.column_stack([a, 0 * a, 0 * a])
    b = np.arange(spacing, 2.0 + spacing / 2, spacing)
    second = np.column_stack([2 + b * np.cos(angle), b * np.sin(angle), 0 * b + angle])
    return np.vstack([first, second])


def curvature(poses):
    ds = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    return np.abs(wrap(np.diff(poses[:, 2]))) / np.maximum(ds, 1e-9)


def test_rounds_the_corner_keeps_the_ends_and_the_total_turn():
    path = corner_path()
    smooth = smooth_path(path, 0.8, start_heading=0.0)
    assert curvature(path).max() > 5.0  # the corner turns 0.7 rad within one step
    assert curvature(smooth).max() < 0.8  # spread over ~1 m: w <= 0.24 rad/s at 0.3 m/s
    np.testing.assert_allclose(smooth[0, :2], path[0, :2], atol=1e-9)
    np.testing.assert_allclose(smooth[-1], path[-1], atol=1e-9)
    assert np.sum(wrap(np.diff(smooth[:, 2]))) == pytest.approx(0.7, abs=0.05)


def test_prepare_path_smooths_forward_paths_only():
    path = corner_path()
    goal = path[-1]
    plain = prepare_path(path, path[0], goal)
    smoothed = prepare_path(path, path[0], goal, smoothing_m=0.8)
    assert curvature(smoothed.poses).max() < 0.2 * curvature(plain.poses).max()
    turn = np.vstack([path[:5], path[4] + [0, 0, 0.5], path[4] + [0.3, 0, 0.5]])  # in place
    manoeuvre = prepare_path(turn, turn[0], turn[-1], smoothing_m=0.8)
    np.testing.assert_array_equal(manoeuvre.poses, prepare_path(turn, turn[0], turn[-1]).poses)


def test_negative_smoothing_is_a_config_error():
    with pytest.raises(ConfigError, match="reference.path_smoothing_m"):
        ReferenceConfig(path_smoothing_m=-0.1)
