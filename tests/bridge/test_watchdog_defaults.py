"""Watchdogs on by default: the shipped config watches every link it has, a scan link without a
staleness bound is a ConfigError, and the scans stop acts at the first tick past the bound (the
end-to-end check with the shipped config is in test_goals_e2e.py)."""

from __future__ import annotations

import pytest

from jaxwheel.bridge.config import BridgeConfig, default_config_path, load_config
from jaxwheel.bridge.watchdog import Watchdog
from jaxwheel.errors import ConfigError

PERIOD = 0.05


def test_shipped_config_watches_the_scans_it_is_given():
    cfg = load_config(BridgeConfig, default_config_path("bridge"), ["scan_port=5000"])
    assert cfg.watchdog.scan_stale_s > 0 and cfg.watchdog.odom_stale_periods > 0
    assert BridgeConfig(scan_port=5000).watchdog.scan_stale_s > 0  # the schema's default too
    load_config(BridgeConfig, default_config_path("bridge"))  # no scan link: nothing to watch


@pytest.mark.parametrize("bound", ["0", "0.0"])
def test_a_scan_link_without_a_staleness_bound_is_a_config_error(bound):
    with pytest.raises(ConfigError, match=r"^watchdog.scan_stale_s: must be > 0 with scan_port="):
        load_config(BridgeConfig, default_config_path("bridge"),
                    ["scan_port=5000", f"watchdog.scan_stale_s={bound}"])


def test_the_scans_stop_acts_at_the_first_tick_past_the_bound():
    cfg = load_config(BridgeConfig, default_config_path("bridge"), ["scan_port=5000"])
    bound = cfg.watchdog.scan_stale_s
    dog = Watchdog(cfg.watchdog, PERIOD, scans_required=True, t0=0.0)
    ticks = [k * PERIOD for k in range(int(2 * bound / PERIOD))]
    verdicts = [dog.check(t, True, "", t, 0.0)[0] for t in ticks]  # odometry fresh, one scan at 0
    first_stop = ticks[verdicts.index(False)]
    assert bound < first_stop <= bound + PERIOD + 1e-9
    assert all(verdicts[:verdicts.index(False)]) and dog.stops[-1].kind == "scans"
