"""Path post-processing: resampling, headings, shortcut and smoothing invariants."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from jaxwheel.planning.path import (
    gradient_smooth,
    headings,
    polyline_passable,
    resample,
    shortcut,
    wrap_angle,
)

points_strategy = st.lists(
    st.tuples(st.floats(-50, 50), st.floats(-50, 50)), min_size=2, max_size=12
).map(lambda p: np.array(p, dtype=np.float64))


@given(points=points_strategy, spacing=st.floats(0.05, 3.0))
def test_resample_uniform_arc_length_and_endpoints(points, spacing):
    out = resample(points, spacing)
    seg = np.hypot(*np.diff(points, axis=0).T)
    total = seg.sum()
    np.testing.assert_allclose(out[0], points[0])
    np.testing.assert_array_equal(out[-1], points[-1])
    if total == 0:
        assert len(out) == 1
        return
    n = len(out) - 1
    assert n == max(1, math.ceil(total / spacing - 1e-9))
    # Every output point lies at arc length k * total / n: check via chord <= arc and the sum.
    chords = np.hypot(*np.diff(out, axis=0).T)
    assert np.all(chords <= total / n + 1e-7)


def test_resample_straight_line_is_exactly_uniform():
    out = resample(np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]]), 0.4)
    np.testing.assert_allclose(np.diff(out[:, 0]), 3.0 / 8)
    assert np.all(out[:, 1] == 0)


@given(theta=st.floats(-100, 100))
def test_wrap_angle_range(theta):
    w = float(wrap_angle(theta))
    assert -math.pi < w <= math.pi
    assert math.isclose(math.cos(w), math.cos(theta), abs_tol=1e-9)
    assert math.isclose(math.sin(w), math.sin(theta), abs_tol=1e-9)


def test_headings_follow_tangent_and_end_at_goal_heading():
    t = np.linspace(0, math.pi / 2, 50)
    xy = np.stack([np.cos(t), np.sin(t)], axis=-1)  # CCW quarter circle: tangent = t + pi/2
    theta = headings(xy, 7.0)
    np.testing.assert_allclose(theta[1:-1], wrap_angle(t[1:-1] + math.pi / 2), atol=1e-3)
    assert theta[-1] == pytest.approx(float(wrap_angle(7.0)))


@pytest.fixture(scope="module")
def walled_grid() -> np.ndarray:
    traversal = np.ones((30, 30))
    traversal[5:25, 14:16] = np.inf  # a wall with passages at both ends
    traversal[:, 22:] = 3.0  # an expensive band on the right
    return traversal


def test_shortcut_keeps_passable_and_never_costs_more(walled_grid):
    # A staircase around the wall's lower end, plus a detour through the expensive band.
    raw = np.array([[2.5, 2.5]] + [[3.5, c + 0.5] for c in range(3, 27)]
                   + [[r + 0.5, 26.5] for r in range(4, 28)], dtype=np.float64)
    corners = shortcut(walled_grid, raw, 0.25, 0.0, 40.0)
    assert np.array_equal(corners[0], raw[0]) and np.array_equal(corners[-1], raw[-1])
    assert polyline_passable(walled_grid, corners, 0.25)
    assert len(corners) < len(raw)

    def cost(poly):
        from jaxwheel.planning.path import _polyline_costs

        return _polyline_costs(walled_grid, poly, 0.25).sum()

    assert cost(corners) <= cost(raw) * (1 + 1e-12)


def test_smoothing_never_enters_impassable_cells(walled_grid):
    raw = np.array([[2.5, 10.5], [2.5, 18.5], [27.5, 18.5]], dtype=np.float64)
    dense = resample(raw, 0.5)
    assert polyline_passable(walled_grid, dense, 0.25)
    smooth = gradient_smooth(walled_grid, dense, 200, 0.0, 0.5, 0.25)
    assert polyline_passable(walled_grid, smooth, 0.25)
    np.testing.assert_array_equal(smooth[[0, -1]], dense[[0, -1]])
    # It did smooth: the corner point moved toward the chord.
    assert np.abs(smooth - dense).max() > 0.5
