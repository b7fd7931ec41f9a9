"""Narrow scenario generator (jaxwheel.sim.narrow) and its feasibility proofs."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from jaxwheel.config import CONFIG_DIR
from jaxwheel.errors import ConfigError
from jaxwheel.maps.grid import OccupancyGrid
from jaxwheel.maps.io import load_map
from jaxwheel.robot.params import WheelchairParams
from jaxwheel.sim import narrow
from jaxwheel.sim.narrow_proof import lattice_directions, prove
from jaxwheel.sim.suite import load_suite
from jaxwheel.sim.worlds import footprint_clearance

RES = 0.05
RECT = narrow.footprint_rect(WheelchairParams())  # (-0.25, 0.735, 0.277)
TINY = dict(per_family=2, infeasible_per_family=1)


def small_door(width_cells: int, wall_cells: int = 3) -> OccupancyGrid:
    """Two 2.5 x 3 m rooms, a wall at x in [2.6, 2.6 + wall], a door of ``width_cells``."""
    h, w = 64, 2 * 52 + wall_cells + 2
    data = np.full((h, w), 100, np.int8)
    data[2:h - 2, 2:52] = 0
    data[2:h - 2, 52 + wall_cells:w - 2] = 0
    mid = h // 2
    data[mid - width_cells // 2: mid - width_cells // 2 + width_cells, 52:52 + wall_cells] = 0
    return OccupancyGrid(data, RES, (0.0, 0.0, 0.0))


def cell(v: float) -> float:
    return narrow.centre(v, RES)


START = (cell(1.2), cell(1.1), 0.7)
GOAL = (cell(4.2), cell(1.6), 0.0)


def dense(poses: np.ndarray, step: float = 0.02) -> np.ndarray:
    """The proof path sampled densely (straight drives and in-place turns interpolated)."""
    out = [poses[:1]]
    for a, b in zip(poses[:-1], poses[1:], strict=True):
        turn = math.remainder(b[2] - a[2], 2 * math.pi)
        n = max(1, int(math.ceil((math.hypot(*(b[:2] - a[:2])) + 0.8 * abs(turn)) / step)))
        t = np.arange(1, n + 1)[:, None] / n
        seg = a + t * np.array([b[0] - a[0], b[1] - a[1], turn])
        out.append(seg)
    return np.concatenate(out)


@pytest.mark.parametrize("cells", [13, 20])
def test_door_wide_enough_is_proved_and_the_path_keeps_the_margin(cells):
    grid = small_door(cells)
    proof = prove(grid, START, GOAL, RECT, margin=0.03)
    assert proof.feasible
    assert np.allclose(proof.poses[0], START) and np.allclose(proof.poses[-1], GOAL)
    assert proof.path_length_m >= math.dist(START[:2], GOAL[:2]) - 1e-9
    # An independent clearance (numpy, obstacle squares sampled every res/8: within ~3 mm).
    worst = min(footprint_clearance(grid, p, search=0.2) for p in dense(proof.poses))
    assert worst >= 0.03 - 0.004


def test_door_narrower_than_footprint_plus_margins_is_infeasible():
    # 0.60 m < 0.554 m + 2 x 0.03 m.
    assert not prove(small_door(12), START, GOAL, RECT, margin=0.03).feasible
    # 0.65 m passes at 0.03 m but not at 0.06 m (needs 0.674 m): the rotation centre alone would
    # fit (0.31 m each side), so only the full (x, y, theta) search can tell.
    assert prove(small_door(13), START, GOAL, RECT, margin=0.03).feasible
    deep = prove(small_door(13), START, GOAL, RECT, margin=0.06)
    assert deep.status == "infeasible" and deep.expansions > 1000


def test_lattice_headings():
    dirs = lattice_directions(3)
    assert len(dirs) == 32
    angles = np.degrees(np.arctan2(dirs[:, 1], dirs[:, 0])) % 360
    assert np.all(np.diff(angles) > 0) and {0.0, 45.0, 90.0, 180.0} <= set(np.round(angles, 9))


@pytest.mark.parametrize("family", narrow.FAMILIES)
@pytest.mark.parametrize("width", [0.53, 0.73, 0.812, 0.97])
def test_rasterised_width_within_one_cell(family, width):
    cfg = narrow.NarrowConfig()
    rng = np.random.default_rng(3)
    drawn = narrow._draw(family, rng, cfg, [width, width])
    clear = narrow.clear_width(drawn["grid"], drawn["passage"])
    assert abs(clear - width) <= RES + 1e-9
    assert clear == pytest.approx(round(clear / RES) * RES)


@pytest.fixture(scope="module")
def tiny_suite():
    return narrow.generate(narrow.NarrowConfig(seed=5, **TINY))


def test_scenarios_start_goal_clear_and_labels_agree_with_width(tiny_suite):
    assert [s.family for s in tiny_suite] == [f for f in narrow.FAMILIES for _ in range(2)]
    for s in tiny_suite:
        for pose in (s.start, s.goal):
            assert footprint_clearance(s.grid, pose, search=0.5) >= 0.2 - 0.004, s.name
        assert s.required_width_m == pytest.approx(0.554 + 0.06)
        if s.clear_width_m < s.required_width_m:
            assert not s.feasible and s.expected_outcome == "safe_stop", s.name
        if s.feasible:
            assert s.expected_outcome == "reached" and s.proof.path_length_m > 0


def test_same_seed_same_suite(tiny_suite):
    again = narrow.generate(narrow.NarrowConfig(seed=5, **TINY))
    other = narrow.generate(narrow.NarrowConfig(seed=6, **TINY))
    cfg = narrow.NarrowConfig(seed=5, **TINY)
    for a, b in zip(tiny_suite, again, strict=True):
        assert np.array_equal(a.grid.data, b.grid.data)
        assert narrow.suite_entry(a, "m.yaml", cfg) == narrow.suite_entry(b, "m.yaml", cfg)
    assert any(a.start != b.start or a.grid.shape != b.grid.shape
               for a, b in zip(tiny_suite, other, strict=True))
    # Asking for more scenarios keeps the first ones.
    more = narrow.make_scenario(narrow.NarrowConfig(seed=5, per_family=4,
                                                    infeasible_per_family=1),
                                "door", 1, WheelchairParams())
    assert more.start == tiny_suite[1].start


@pytest.mark.parametrize("kwargs, field", [
    ({"per_family": 0}, "per_family"),
    ({"per_family": 2, "infeasible_per_family": 3}, "infeasible_per_family"),
    ({"families": ["door", "spiral"]}, "families"),
    ({"door": narrow.DoorFamily(width_m=[0.7, 6.0])}, "door.width_m"),
    ({"door": narrow.DoorFamily(width_m=[0.9, 0.7])}, "door.width_m"),
    ({"side_door": narrow.CorridorFamily(corridor_width_m=[0.2, 1.0])},
     "side_door.corridor_width_m"),
    ({"office_gap": narrow.OfficeFamily(gap_m=[0.75, 4.0])}, "office_gap.gap_m"),
    ({"proof": narrow.ProofConfig(margin_m=-0.01)}, "proof.margin_m"),
])
def test_bad_input_is_a_config_error(kwargs, field):
    with pytest.raises(ConfigError, match=f"narrow.{field}"):
        narrow.NarrowConfig(**kwargs)


def compose_app(overrides: list[str]):
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        return compose(config_name="generate_narrow", overrides=overrides)


def test_app_writes_maps_and_a_suite_the_evaluator_loads(tmp_path, capsys):
    from jaxwheel.apps import generate_narrow

    cfg = compose_app([f"out={tmp_path}", "narrow.per_family=1",
                       "narrow.infeasible_per_family=0", "narrow.seed=2"])
    result = generate_narrow.run(cfg)
    assert result["scenarios"] == 4
    doc = json.loads((tmp_path / "suite.json").read_text())
    assert doc["generator"]["narrow"]["seed"] == 2
    specs = load_suite(tmp_path / "suite.json")
    assert [s.error for s in specs] == [""] * 4
    for spec, entry in zip(specs, doc["episodes"], strict=True):
        assert load_map(spec.map_path).resolution == RES
        assert spec.map_path.endswith(".yaml") and (tmp_path / "maps").is_dir()
        assert entry["family"] in narrow.FAMILIES and entry["expected_outcome"] == "reached"
    assert "office_gap: 1 feasible" in capsys.readouterr().out


def test_app_bad_override_names_the_field():
    from jaxwheel.apps import generate_narrow

    with pytest.raises(ConfigError, match="narrow.per_family"):
        generate_narrow.narrow_config(compose_app(["narrow.per_family=0"]).narrow)
    with pytest.raises(ConfigError, match="narrow.door.widht_m"):
        generate_narrow.narrow_config(compose_app(["+narrow.door.widht_m=[0.7,0.8]"]).narrow)


def test_committed_suite_is_what_the_generator_makes():
    """configs/suites/narrow48.json: 48 scenarios, 12 per family, some infeasible; its first
    scenario of each family regenerates identically from the recorded settings."""
    from jaxwheel.apps.generate_narrow import narrow_config

    path = f"{CONFIG_DIR}/suites/narrow48.json"
    doc = json.loads(open(path).read())
    episodes = doc["episodes"]
    assert len(episodes) >= 48
    for family in narrow.FAMILIES:
        mine = [e for e in episodes if e["family"] == family]
        assert len(mine) == 12 and 0 < sum(not e["feasible"] for e in mine) < 12
    cfg = narrow_config(doc["generator"]["narrow"])
    specs = {s.name: s for s in load_suite(path)}
    for family in narrow.FAMILIES:
        s = narrow.make_scenario(cfg, family, 2, WheelchairParams())
        assert np.array_equal(load_map(specs[s.name].map_path).data, s.grid.data)
        entry = next(e for e in episodes if e["name"] == s.name)
        assert entry == narrow.suite_entry(s, entry["map"], cfg)


def test_suite_expected_outcome_is_parsed_and_scored(tmp_path):
    from jaxwheel.sim.app import aggregate, aggregate_line, build_results
    from jaxwheel.sim.suite import parse_entry

    base = {"map": "m.yaml", "start": [0, 0, 0], "goal": [1, 0, 0]}
    assert parse_entry({**base, "expected_outcome": "safe_stop"}, 0, tmp_path).expected_outcome \
        == "safe_stop"
    assert parse_entry(base, 0, tmp_path).expected_outcome is None
    bad = parse_entry({**base, "name": "x", "expected_outcome": "stop"}, 0, tmp_path)
    assert "expected_outcome" in bad.error and "'stop'" in bad.error
    specs = [parse_entry({**base, "name": n, "expected_outcome": e}, i, tmp_path)
             for i, (n, e) in enumerate([("a", "reached"), ("b", "safe_stop"),
                                         ("c", "safe_stop")])]
    records = [{"name": n, "seed": 0, "outcome": o}
               for n, o in (("a", "reached"), ("b", "safe_stop"), ("c", "timeout"))]
    results = build_results(records, [(s, 0) for s in specs])
    assert [e["as_expected"] for e in results["episodes"]] == [True, True, False]
    agg = results["aggregate"]
    assert agg["as_expected"] == 2 and agg["expected_scored"] == 3 and agg["reached"] == 1
    assert "as_expected 0.67" in aggregate_line(agg)
    assert "as_expected" not in aggregate(records)  # suites without expectations: unchanged
