"""The reference along manoeuvre paths (reverse segments, in-place rotations, cusps)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from jaxwheel.control.reference import (
    FORWARD,
    REVERSE,
    ROTATE,
    build_reference,
    is_manoeuvre,
    segment_motions,
    wrap,
)
from jaxwheel.planning.path import headings, resample
from tests.control.conftest import straight_path

N, DT, SPEED, DECEL, BLEND = 30, 0.1, 0.3, 0.15, 1.0


def reverse_path(x0, x1, heading=0.0, n=None):
    """Chair poses facing ``heading`` while moving from x0 to x1 < x0 (backwards)."""
    n = n or int(round(abs(x1 - x0) / 0.05)) + 1
    return np.stack([np.linspace(x0, x1, n), np.zeros(n), np.full(n, heading)], axis=-1)


def rotation(xy, th0, th1, n=20):
    th = np.linspace(th0, th1, n)
    return np.column_stack([np.full(n, xy[0]), np.full(n, xy[1]), th])


def test_motion_classes_of_segments():
    fwd = straight_path(0.0, 1.0, 0.0)
    back = reverse_path(1.0, 0.0)
    turn = rotation((0.0, 0.0), 0.0, 1.0)
    path = np.concatenate([fwd, back[1:], turn[1:]])
    _, dtheta, kind = segment_motions(path)
    n_f, n_b = len(fwd) - 1, len(back) - 1
    assert np.all(kind[:n_f] == FORWARD)
    assert np.all(kind[n_f : n_f + n_b] == REVERSE)
    assert np.all(kind[n_f + n_b :] == ROTATE)
    assert float(np.sum(dtheta[n_f + n_b :])) == pytest.approx(1.0)
    assert is_manoeuvre(path) and not is_manoeuvre(fwd)


def test_planned_a_star_style_paths_are_not_manoeuvres():
    # Tangent headings (as jaxwheel.planning.path.headings writes them) and any goal heading.
    t = np.linspace(0, math.pi, 40)
    xy = resample(np.column_stack([np.cos(t), np.sin(t)]), 0.05)
    for goal_heading in (0.0, -2.0, math.pi):
        path = np.column_stack([xy, headings(xy, goal_heading)])
        assert not is_manoeuvre(path)


def test_reverse_reference_moves_backwards_facing_the_path_heading():
    path = reverse_path(3.0, 0.0, heading=0.0)
    goal = path[-1]
    ref = build_reference(path, np.array([3.0, 0.0, 0.0]), goal, N, DT, SPEED, DECEL, BLEND,
                          goal_heading=False, reverse_speed=0.2)
    assert np.all(np.diff(ref.poses[:, 0]) <= 1e-12)  # x decreases: backwards
    np.testing.assert_allclose(ref.poses[:, 2], 0.0, atol=1e-12)  # still facing +x
    speeds = -np.diff(ref.poses[:, 0]) / DT
    assert speeds.max() <= 0.2 + 1e-9  # the reverse limit
    assert speeds.max() == pytest.approx(0.2, abs=0.02)  # and it does cruise
    assert ref.remaining == pytest.approx(3.0 * SPEED / 0.2)  # progress metres at cruise time


def test_reference_stops_at_a_cusp():
    fwd = straight_path(0.0, 1.0, 0.0)
    back = reverse_path(1.0, 0.5)
    path = np.concatenate([fwd, back[1:]])
    ref = build_reference(path, np.array([0.6, 0.0, 0.0]), path[-1], 60, DT, SPEED, DECEL,
                          BLEND, reverse_speed=0.2)
    x = ref.poses[:, 0]
    k = int(np.argmax(x))
    assert x[k] == pytest.approx(1.0, abs=1e-4)  # goes all the way to the cusp
    v_in, v_out = (x[k] - x[k - 1]) / DT, (x[k] - x[k + 1]) / DT
    # Braking and starting at DECEL: the steps into and out of the cusp are slow (a step that
    # straddles the stop moves at most 2 * (a dt^2 / 2)).
    assert v_in <= DECEL * DT + 1e-9 and v_out <= DECEL * DT + 1e-9
    cruise = np.abs(np.diff(x)) / DT
    assert cruise.max() > 0.15  # it does move between (0.2 backwards, 0.3 forwards)
    assert np.all(np.diff(x[k:]) <= 1e-12)


def test_in_place_rotation_advances_with_the_chairs_heading():
    turn = rotation((1.0, 0.0), 0.0, math.pi / 2, 40)
    path = np.concatenate([straight_path(0.0, 1.0, 0.0), turn[1:],
                           np.column_stack([np.full(20, 1.0), np.linspace(0.0, 1.0, 20),
                                            np.full(20, math.pi / 2)])[1:]])
    goal = path[-1]
    remaining = []
    for heading in (0.2, 0.7, 1.2):
        ref = build_reference(path, np.array([1.0, 0.0, heading]), goal, N, DT, SPEED, DECEL,
                              BLEND, turn_rate=0.2)
        np.testing.assert_allclose(ref.poses[0, :2], [1.0, 0.0], atol=1e-9)
        assert ref.poses[0, 2] == pytest.approx(heading, abs=1e-9)  # projected by heading
        rates = np.diff(np.unwrap(ref.poses[:, 2])) / DT
        assert rates.max() <= 0.2 + 1e-9 and rates.min() >= -1e-9
        remaining.append(ref.remaining)
    assert remaining[0] > remaining[1] > remaining[2]  # turning counts as progress


def test_a_small_junction_turn_does_not_stop_the_reference():
    a = straight_path(0.0, 1.0, 0.0)
    turn = rotation((1.0, 0.0), 0.0, 0.1, 5)
    b = np.column_stack([np.linspace(1.0, 2.0, 21), np.zeros(21), np.full(21, 0.1)])
    path = np.concatenate([a, turn[1:], b[1:]])
    ref = build_reference(path, np.array([0.5, 0.0, 0.0]), path[-1], N, DT, SPEED, DECEL,
                          BLEND, turn_rate=0.2)
    speeds = np.hypot(*np.diff(ref.poses[:, :2], axis=0).T) / DT
    # The 0.1 rad turn is folded into the next segment: slower there (turn-rate limit), but
    # never a halt, and the heading arrives.
    assert speeds.min() > 0.2 * SPEED
    assert ref.poses[-1, 2] == pytest.approx(0.1)


@given(st.floats(0.3, 3.0), st.floats(0.05, 0.3), st.floats(-3.0, 3.0), st.floats(0.0, 1.0))
def test_reverse_reference_respects_its_limits(length, reverse_speed, heading, start_frac):
    path = reverse_path(length, 0.0, heading=heading)
    c, s = math.cos(heading), math.sin(heading)
    # The same path rotated to the heading (travel opposite to it).
    xy = np.column_stack([path[:, 0] * c, path[:, 0] * s])
    path = np.column_stack([xy, np.full(len(xy), heading)])
    pose = np.array([*(xy[0] + start_frac * (xy[-1] - xy[0])), heading])
    ref = build_reference(path, pose, path[-1], N, DT, SPEED, DECEL, BLEND,
                          reverse_speed=reverse_speed)
    step = np.diff(ref.poses[:, :2], axis=0)
    speeds = np.hypot(*step.T) / DT
    assert speeds.max() <= reverse_speed + 1e-9
    travel = step[speeds > 1e-9]
    assert np.all(travel @ np.array([c, s]) <= 1e-12)  # never forwards
    np.testing.assert_allclose(wrap(ref.poses[:, 2] - heading), 0.0, atol=1e-9)
    assert ref.remaining == pytest.approx((1 - start_frac) * length * SPEED / reverse_speed,
                                          abs=1e-6)


def test_in_place_turns_one_way_and_back_are_driven_as_their_net_turn():
    """0 -> -0.2 -> 0.6 rad on the spot (the planner's lattice makes such turns) is one turn by
    +0.6: the reference never turns back towards -0.2. Turning both ways within the horizon
    stalled a chair in turtlebot3_world (the MPC smoothed it into standing still)."""
    fwd = straight_path(0.0, 1.0, 0.0)
    turn = np.concatenate([rotation((1.0, 0.0), 0.0, -0.2, 5), rotation((1.0, 0.0), -0.2, 0.6)[1:]])
    leave = np.column_stack([1.0 + np.linspace(0.0, 1.0, 21) * math.cos(0.6),
                             np.linspace(0.0, 1.0, 21) * math.sin(0.6), np.full(21, 0.6)])
    path = np.concatenate([fwd, turn[1:], leave[1:]])
    for heading in (0.0, 0.3):
        ref = build_reference(path, np.array([1.0, 0.0, heading]), path[-1], N, DT, SPEED,
                              DECEL, BLEND, turn_rate=0.2)
        assert np.all(np.diff(ref.poses[:, 2]) >= -1e-9), ref.poses[:, 2]
        assert ref.poses[-1, 2] > heading + 0.1  # under way towards 0.6 at 0.2 rad/s


def test_prepared_manoeuvre_reference_is_the_same_every_cycle():
    # build_reference keeps the manoeuvre's preparation in the PreparedPath (done once a path):
    # the same references as preparing it anew each cycle, poses along a reverse + turn path.
    from jaxwheel.control.reference import manoeuvre_reference, prepare_path

    path = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.5, 0.0, 0.1], [0.5, 0.0, 1.2],
                     [0.2, 0.0, 1.2], [0.2, 0.0, 1.25], [0.2, 0.4, 1.25]])
    prepared = prepare_path(path, path[0], path[-1])
    for pose in ([0.1, 0.02, 0.0], [0.5, 0.0, 0.6], [0.3, 0.01, 1.2], [0.2, 0.3, 1.3]):
        got = build_reference(prepared, np.array(pose), path[-1], N, DT, SPEED, DECEL, BLEND,
                              reverse_speed=0.2, turn_rate=0.8)
        want = manoeuvre_reference(prepared.poses, np.array(pose), N, DT, SPEED, DECEL, 0.2, 0.8)
        np.testing.assert_array_equal(got.poses, want.poses)
        assert (got.remaining, got.lateral_error, got.segment) == \
            (want.remaining, want.lateral_error, want.segment)
    assert len(prepared.manoeuvre_cache) == 1


def test_compiled_progress_integration_is_the_python_loop():
    # The numba kernel runs the same float operations in the same order as its Python source.
    from jaxwheel.control.reference import _integrate_progress

    rng = np.random.default_rng(0)
    for _ in range(20):
        stops = np.sort(rng.uniform(0.0, 2.0, rng.integers(1, 5)))
        s, v = float(rng.uniform(0.0, stops[0])), float(rng.uniform(0.0, 0.3))
        args = (s, v, stops, N, DT / 10, 10, SPEED, DECEL)
        np.testing.assert_array_equal(_integrate_progress(*args),
                                      _integrate_progress.py_func(*args))
