"""controller=slerp_mpc_fast (configs/controller/slerp_mpc_fast.yaml) validates and builds the
solver it documents: one refined start, no sampled candidates, the rest slerp_mpc's."""

from hydra import compose, initialize_config_dir

from jaxwheel.config import CONFIG_DIR, register_configs, to_object
from jaxwheel.control.mpc import MPCSettings


def _controller(preset: str):
    register_configs()
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        cfg = compose(config_name="config", overrides=[f"controller={preset}"])
    return to_object(cfg.controller, "controller"), to_object(cfg.robot, "robot")


def test_fast_preset_is_slerp_mpc_with_one_start_and_no_samples():
    fast, robot = _controller("slerp_mpc_fast")
    default, _ = _controller("slerp_mpc")
    settings = MPCSettings.from_config(fast, robot)
    assert (settings.n_refine, settings.n_samples, settings.n_candidates) == (1, 0, 5)
    assert fast.name == default.name == "slerp_mpc"
    # Only the solver's two knobs differ from the default controller.
    fast.solver.n_refine, fast.solver.n_samples = default.solver.n_refine, default.solver.n_samples
    assert fast == default
