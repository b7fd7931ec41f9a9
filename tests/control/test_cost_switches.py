"""controller/cost=paper and the switches of our extra cost terms (controller.cost.terms)."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from jaxwheel.config import CONFIG_DIR, register_configs, to_object
from jaxwheel.control import ControllerConfig, CostWeights, make_controller
from jaxwheel.control.config import CostTermsConfig
from jaxwheel.control.cost import EXTRA_TERMS, PAPER_TERMS, TERM_NAMES, TERMS, cost_terms
from jaxwheel.errors import ConfigError
from tests.control.conftest import controller_problem, make_sdf, straight_path


def composed(overrides):
    register_configs()
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        return compose(config_name="evaluate", overrides=overrides).controller


def test_every_extra_term_has_a_switch():
    assert set(PAPER_TERMS) | set(EXTRA_TERMS) == set(TERM_NAMES)
    assert {f.name for f in dataclasses.fields(CostTermsConfig)} == set(EXTRA_TERMS)


@pytest.mark.parametrize("controller", ["slerp_mpc", "ipopt_mpc"])
def test_paper_cost_switches_every_extra_term_and_the_accel_limits_off(controller):
    ours = to_object(composed([f"controller={controller}"]), f"controller/{controller}"
                     if controller != "slerp_mpc" else "controller")
    assert all(dataclasses.asdict(ours.cost.terms).values()) and ours.use_accel_limits
    paper = composed([f"controller={controller}", "controller/cost=paper",
                      "controller.cost.terms.obstacle=true"])
    cfg = to_object(paper, f"controller/{controller}" if controller != "slerp_mpc"
                    else "controller")
    on = {k for k, v in dataclasses.asdict(cfg.cost.terms).items() if v}
    assert on == {"obstacle"} and not cfg.use_accel_limits


def test_a_switch_that_is_not_a_bool_is_a_config_error():
    with pytest.raises(ConfigError, match="cost.terms.heading"):
        CostTermsConfig(heading="yes")


def test_switched_off_terms_leave_the_cost_and_the_rest_is_unchanged(robot):
    sdf = make_sdf(boxes=[(2.0, 2.3, 0.6, 0.9)])
    ours = make_controller(ControllerConfig(), robot, 0.1)
    off = dict.fromkeys(EXTRA_TERMS, False) | {"obstacle": True}
    paper = make_controller(ControllerConfig(cost={"terms": off}), robot, 0.1)
    ref = straight_path(1.0, 2.5, 1.0, ours.cfg.horizon + 1)
    controls = jnp.asarray(np.random.default_rng(0).uniform(
        [-0.2, -0.2], [0.4, 0.2], (ours.cfg.horizon, 2)), jnp.float32)
    args = ([1.0, 1.0, 0.0], [0.1, 0.0], ref, sdf, ref[-1])
    a, b = (controller_problem(c, *args) for c in (ours, paper))
    ta = cost_terms(controls, a, a.weights, ours.settings.cost)
    tb = cost_terms(controls, b, b.weights, paper.settings.cost)
    for name in TERM_NAMES:
        kept = name in PAPER_TERMS or name == "obstacle"
        assert float(tb[name]) == (float(ta[name]) if kept else 0.0), name
    assert float(ta["heading"]) > 0 and float(ta["obstacle"]) > 0  # the test can fail
    weights = CostWeights.from_config(paper.cfg.weights)
    field = TERMS["effort_w"][0]  # a switch is named by its term, it zeroes the term's weight
    assert float(getattr(paper.weights, field)) == 0 and float(getattr(weights, field)) > 0
