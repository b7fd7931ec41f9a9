"""Goal tests and metrics."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from jaxwheel.errors import ConfigError
from jaxwheel.sim.config import GoalToleranceConfig
from jaxwheel.sim.outcomes import at_goal, goal_errors, path_length, rms_jerk, wrap

TOL = GoalToleranceConfig()


def test_all_three_conditions_are_needed():
    goal = np.array([1.0, 2.0, 0.5])
    assert at_goal([1.05, 2.05, 0.55], [0.01, 0.0], goal, TOL)
    assert not at_goal([1.09, 2.09, 0.5], [0.0, 0.0], goal, TOL)  # 0.127 m away
    assert not at_goal([1.0, 2.0, 0.65], [0.0, 0.0], goal, TOL)  # heading 0.15 rad off
    assert not at_goal([1.0, 2.0, 0.5], [0.03, 0.0], goal, TOL)  # still moving


def test_heading_free_goal_and_configurable_tolerances():
    tol = GoalToleranceConfig(position_m=1.0, heading_rad=None, speed_mps=10.0)
    assert at_goal([1.9, 0.0, 3.0], [0.4, 0.0], [1.0, 0.0, 0.0], tol)
    assert not at_goal([2.1, 0.0, 0.0], [0.0, 0.0], [1.0, 0.0, 0.0], tol)
    with pytest.raises(ConfigError, match="position_m"):
        GoalToleranceConfig(position_m=0.0)


@given(st.floats(-20, 20), st.floats(-20, 20))
def test_heading_error_wraps(a, b):
    _, err = goal_errors([0, 0, a], [0, 0, b])
    assert 0 <= err <= np.pi + 1e-12
    assert err == pytest.approx(abs(np.angle(np.exp(1j * (a - b)))), abs=1e-9)
    assert -np.pi < wrap(a) <= np.pi


def test_metrics():
    assert path_length(np.array([[0, 0, 0], [3, 4, 0], [3, 5, 1]])) == pytest.approx(6.0)
    t = np.arange(0, 5, 0.1)
    # Jerk = d^2 v / dt^2; v = t^2 / 2 has jerk 1 and the central second difference is exact.
    assert rms_jerk(0.5 * t**2, 0.1) == pytest.approx(1.0)
