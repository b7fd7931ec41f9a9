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


def test_no_kink_where_the_start_offset_fades_out():
    # the chair 0.4 rad off the path's first segment: the smoothing starts along its heading
    # and fades the offset out by a smoothstep (a linear fade left a 2.5-2.9 1/m kink at sigma)
    path = corner_path()
    smooth = smooth_path(path, 0.8, start_heading=0.4)
    assert curvature(smooth).max() < 1.0
    np.testing.assert_allclose(smooth[0, :2], path[0, :2], atol=1e-9)


def test_the_smoothed_path_leaves_the_chair_along_its_heading():
    # the A* path leaves at 0 rad, the chair faces 0.3 rad: the reference starts at 0.3 rad
    for heading in (0.3, -0.3):
        smooth = smooth_path(corner_path(), 0.8, start_heading=heading)
        assert smooth[0, 2] == pytest.approx(heading, abs=0.03)


def reference_turn_rates(path, **kw):
    from jaxwheel.control.reference import build_reference

    prepared = prepare_path(path, path[0], path[-1], goal_heading=False, smoothing_m=0.8)
    pose = np.array([1.2, 0.0, 0.0])
    ref = build_reference(prepared, pose, path[-1], 30, 0.1, 0.3, 0.15, 1.0,
                          goal_heading=False, **kw)
    return np.abs(np.diff(np.unwrap(ref.poses[:, 2]))) / 0.1, ref


def test_curve_turn_rate_slows_the_reference_in_the_corner():
    plain, _ = reference_turn_rates(corner_path())
    capped, ref = reference_turn_rates(corner_path(), curve_turn_rate=0.07)
    assert plain.max() > 0.11  # 0.3 m/s through the rounded corner
    assert capped.max() < 0.075
    step = np.hypot(*np.diff(ref.poses[:, :2], axis=0).T) / 0.1
    assert step.min() < 0.25 and step.max() <= 0.3 + 1e-6  # slower in the corner, never faster


def test_curve_turn_rate_leaves_a_straight_path_alone():
    straight = corner_path(angle=0.0)
    _, plain = reference_turn_rates(straight)
    _, capped = reference_turn_rates(straight, curve_turn_rate=0.1)
    np.testing.assert_allclose(capped.poses, plain.poses, atol=2e-3)


def test_negative_curve_turn_rate_is_a_config_error():
    with pytest.raises(ConfigError, match="reference.curve_turn_rate"):
        ReferenceConfig(curve_turn_rate=-0.1)
    with pytest.raises(ConfigError, match="reference.curve_window_m"):
        ReferenceConfig(curve_window_m=0.0)


def test_a_few_centimetre_start_wiggle_does_not_make_a_manoeuvre():
    # a mid-route replan on paper_corridor: 6 cm back at the chair, then forward
    wiggle = np.array([[-1.221, -0.776, -0.563], [-1.251, -0.77, -0.583], [-1.281, -0.764, -0.603],
                       [-1.239, -0.791, -0.578], [-1.197, -0.818, -0.553]])
    path = np.vstack([wiggle, wiggle[-1] + corner_path()[1:] @ np.diag([1, 1, 0])])
    kept = prepare_path(path, path[0], path[-1], smoothing_m=0.8)
    assert kept.manoeuvre  # off by default
    forward = prepare_path(path, path[0], path[-1], smoothing_m=0.8, start_wiggle=(0.15, 0.3))
    assert not forward.manoeuvre
    np.testing.assert_allclose(forward.poses[0, :2], wiggle[2, :2])
    # a real manoeuvre (0.5 m reverse) stays one
    back = np.vstack([path[:1], path[:1] + [-0.5, 0, 0], path[:1] + [0.5, 0.0, 0.0]])
    assert prepare_path(back, back[0], back[-1], smoothing_m=0.8,
                        start_wiggle=(0.15, 0.3)).manoeuvre
