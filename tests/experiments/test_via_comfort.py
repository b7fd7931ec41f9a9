"""The via-point comfort ablation's report (jaxwheel.apps.via_comfort) on recorded results."""

import json

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from jaxwheel.apps import via_comfort
from jaxwheel.config import CONFIG_DIR
from jaxwheel.errors import ConfigError


def write(out, setting, suite, turned):
    d = out / setting / suite
    d.mkdir(parents=True)
    eps = [{"name": f"{suite}_{i}", "seed": 0, "outcome": "reached", "sim_time_s": 30.0 + i,
            "comfort": {"total_heading_change_rad": t, "excess_rotation_rad": t - 1.0,
                        "w_saturated_fraction": 0.1, "w_reversals": 2,
                        "ang_jerk_p95": 0.5, "seat_wd_rms": 0.02}}
           for i, t in enumerate(turned)]
    (d / "results.json").write_text(json.dumps({"episodes": eps}))


@pytest.fixture(scope="module")
def cfg(tmp_path_factory):
    out = tmp_path_factory.mktemp("ablation")
    rng = np.random.default_rng(0)
    base = 3.0 + rng.random(10)
    write(out, "sclerp", "paper_corridor", base)
    write(out, "none", "paper_corridor", base + 0.5)  # turns 0.5 rad more on every episode
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        cfg = compose(config_name="via_comfort", overrides=[
            "run=false", f"out={out}", "bootstrap_resamples=999"])
    cfg.settings = {"sclerp": [], "none": ["controller=mpc_no_via"]}
    cfg.suites = {"paper_corridor": ["seeds=8"]}
    return cfg


def test_report_pairs_the_same_episodes_and_says_which_turns_less(cfg):
    result = via_comfort.run(cfg)
    test = result["paired"]["none"]["total_heading_change_rad"]
    assert test["n"] == 10 and test["median_difference"] == pytest.approx(0.5)
    assert test["p_value"] < 0.01
    text = (via_comfort.Path(cfg.out) / "via_comfort.md").read_text()
    assert "sclerp's ride is more directional than none's" in text
    assert "sclerp turns 0.50 rad (12 %) less" in text
    assert (via_comfort.Path(cfg.out) / "via_comfort.png").read_bytes()[:4] == b"\x89PNG"


def test_missing_results_name_the_setting(cfg, tmp_path):
    from omegaconf import OmegaConf

    bad = OmegaConf.merge(cfg, {"out": str(tmp_path)})
    with pytest.raises(ConfigError, match="no results for settings"):
        via_comfort.run(bad)


def test_blocks_per_suite_and_pooled_with_suites_of(cfg, tmp_path):
    from omegaconf import OmegaConf

    rng = np.random.default_rng(1)
    for suite in ("paper_corridor", "public"):
        base = 3.0 + rng.random(6)
        write(tmp_path, "sclerp", suite, base)
        write(tmp_path, "none", suite, base + 0.3)
    write(tmp_path, "gamma_5", "paper_corridor", 3.0 + rng.random(6))
    two = OmegaConf.merge(cfg, {"out": str(tmp_path)})
    two.settings = {"sclerp": [], "none": ["controller=mpc_no_via"],
                    "gamma_5": ["controller.weights.gamma=5"]}
    two.suites = {"paper_corridor": ["seeds=8"], "public": ["seeds=1"]}
    two.suites_of = {"gamma_5": ["paper_corridor"]}
    result = via_comfort.run(two)
    blocks = result["blocks"]
    assert list(blocks) == ["paper_corridor", "public", "all suites pooled"]
    assert "gamma_5" in blocks["paper_corridor"]["rows"] and "gamma_5" not in blocks["public"]["rows"]
    assert set(result["rows"]) == {"sclerp", "none"}  # pooled: the settings that ran both
    assert result["paired"]["none"]["total_heading_change_rad"]["n"] == 12
    assert (tmp_path / "via_comfort_public.png").is_file()
    bad = OmegaConf.merge(two, {"suites_of": {"gamma_5": ["barn50"]}})
    with pytest.raises(ConfigError, match="suites_of.gamma_5: unknown suites"):
        via_comfort.run(bad)
