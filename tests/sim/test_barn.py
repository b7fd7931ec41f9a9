"""BARN metric (jaxwheel.sim.barn) and the BARN suite files."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from jaxwheel.config import CONFIG_DIR
from jaxwheel.errors import ConfigError
from jaxwheel.maps.grid import OccupancyGrid
from jaxwheel.maps.io import load_map
from jaxwheel.planning import NoPathError
from jaxwheel.sim import barn
from jaxwheel.sim.barn import BarnScoreConfig, barn_score, reference_path_length
from jaxwheel.sim.suite import load_suite

SUITES = f"{CONFIG_DIR}/suites"
times = st.floats(0.01, 500.0, allow_nan=False)


@given(t=times, t_opt=st.floats(0.5, 20.0))
def test_score_is_the_challenge_formula(t, t_opt):
    s = barn_score(True, t, t_opt)
    if t <= 2 * t_opt:
        assert s == pytest.approx(0.5)
    elif t >= 8 * t_opt:
        assert s == pytest.approx(0.125)
    else:
        assert s == pytest.approx(t_opt / t)
    assert barn_score(False, t, t_opt) == 0.0


@given(t1=times, t2=times, t_opt=st.floats(0.5, 20.0))
def test_score_never_rewards_a_slower_run(t1, t2, t_opt):
    lo, hi = sorted((t1, t2))
    assert barn_score(True, lo, t_opt) >= barn_score(True, hi, t_opt)


def test_score_broadcasts_and_ignores_failed_nan_times():
    s = barn_score(np.array([True, False, True]), np.array([4.0, np.nan, 100.0]), 5.0)
    np.testing.assert_allclose(s, [0.5, 0.0, 0.125])


def _room(walls=()):
    d = np.zeros((80, 120), np.int8)
    d[0, :] = d[-1, :] = d[:, 0] = d[:, -1] = 100
    for r0, r1, c0, c1 in walls:
        d[r0:r1, c0:c1] = 100
    return OccupancyGrid(d, 0.05, (0.0, 0.0, 0.0))


def test_reference_in_open_space_is_the_straight_line():
    grid = _room()
    length = reference_path_length(grid, (0.6, 0.7), (5.1, 3.2))
    assert length == pytest.approx(math.hypot(4.5, 2.5), rel=1e-9)


def test_grid_length_matches_scikit_image_mcp():
    """Without the shortcut, the length is the optimal 8-connected path's (cell centres)."""
    from skimage.graph import MCP_Geometric

    from jaxwheel.maps.costmap import distance_transform

    grid = _room(walls=[(0, 55, 40, 44), (25, 80, 80, 84)])  # two offset walls: a zig-zag
    cfg = BarnScoreConfig(any_angle=False)
    start_rc, goal_rc = (10, 10), (70, 110)
    start, goal = (grid.cell_to_world(np.array(rc)) for rc in (start_rc, goal_rc))
    ours = reference_path_length(grid, start, goal, cfg)
    free = distance_transform(grid.data >= 50, grid.resolution) > cfg.clearance_m
    costs = np.where(free, 1.0, np.inf)
    cum, _ = MCP_Geometric(costs, fully_connected=True).find_costs([start_rc], [goal_rc])
    assert ours == pytest.approx(cum[goal_rc] * grid.resolution, rel=1e-9)
    shortcut = reference_path_length(grid, start, goal)
    euclid = float(np.hypot(*(goal - start)))
    assert euclid < shortcut < ours  # any-angle is shorter than the staircase, longer than straight


def test_gap_narrower_than_the_clearance_has_no_path():
    # A wall across the room with a 0.25 m gap: < 2 x 0.165 m.
    grid = _room(walls=[(0, 35, 60, 62), (40, 80, 60, 62)])
    with pytest.raises(NoPathError):
        reference_path_length(grid, (1.0, 2.0), (5.0, 2.0))
    assert reference_path_length(grid, (1.0, 2.0), (5.0, 2.0), BarnScoreConfig(clearance_m=0.05)) > 4


def test_config_validation_names_the_field():
    with pytest.raises(ConfigError, match="optimal_speed_mps"):
        BarnScoreConfig(optimal_speed_mps=0.0)


def test_score_episodes_and_report():
    eps = [{"name": "w", "outcome": "reached", "sim_time_s": 20.0},
           {"name": "w", "outcome": "collision", "sim_time_s": 3.0},
           {"name": "w", "outcome": "timeout", "sim_time_s": 100.0},
           {"name": "other", "outcome": "reached", "sim_time_s": 9.0}]
    scores = barn.score_episodes(eps, {"w": 10.0})
    assert scores[:3] == [pytest.approx(5.0 / 20.0), 0.0, 0.0] and math.isnan(scores[3])
    report = barn.barn_report(eps, scores)
    assert report["success"] == 0.5 and report["collision"] == 0.25
    assert report["timeout"] == 0.25 and report["other"] == 0.0
    assert report["score"] == pytest.approx(0.25 / 3)


@pytest.mark.parametrize("name, indices", [("barn50.json", list(range(0, 300, 6))),
                                           ("barn_tune50.json", list(range(3, 300, 6))),
                                           ("barn300.json", list(range(300)))])
def test_barn_suites_follow_the_challenge(name, indices):
    path = f"{SUITES}/{name}"
    doc = json.loads(open(path).read())
    assert doc["goal_tolerance"] == {"position_m": 1.0, "heading_rad": None}
    assert doc["time_limit_s"] == 100
    assert [e["name"] for e in doc["episodes"]] == [f"barn_{i:03d}" for i in indices]
    specs = load_suite(path)
    assert not any(s.error for s in specs)
    for spec in specs:
        assert spec.goal_tolerance == {"position_m": 1.0, "heading_rad": None}
        assert spec.time_limit_s == 100
    assert all(Path(s.map_path).is_file() for s in specs)


def test_stored_reference_lengths_are_recomputed():
    doc = json.loads(open(f"{SUITES}/barn50.json").read())
    specs = load_suite(f"{SUITES}/barn50.json")
    for entry, spec in list(zip(doc["episodes"], specs, strict=True))[:4]:
        grid = load_map(spec.map_path)
        length = reference_path_length(grid, spec.start, spec.goals[-1])
        assert entry["reference_path_m"] == pytest.approx(length, abs=1e-4)
        # Start and goal are 10 m apart in every BARN world.
        assert 10.0 <= length < 12.0
