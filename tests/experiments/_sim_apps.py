"""Shared helpers of the app tests: a small world on disk, composing configs, loading the apps."""

import importlib
from pathlib import Path

import numpy as np
from hydra import compose, initialize_config_dir

from jaxwheel.config import CONFIG_DIR, register_configs
from jaxwheel.maps.grid import OccupancyGrid
from jaxwheel.maps.io import save_map

REPO = Path(__file__).resolve().parents[2]
# A smaller MPC than the default (shorter compilation), the same as tests/sim/test_episode.py;
# the planar scan and the true pose (the RS-Helios and KISS-ICP defaults cost ~10 ms of CPU a
# step; tests/sim/test_sensing3d.py and test_localization.py test them, test_navigate one run).
FAST = [
    "controller.horizon=20", "controller.dt=0.15", "controller.solver.n_iters=10",
    "controller.solver.n_samples=128", "sim.time_limit_s=40",
    "sim.lidar.model=planar", "sim.localization=true",
]


def small_world(directory: Path) -> Path:
    """A 6 m x 3 m walled room at 0.05 m as a ROS map."""
    d = np.zeros((60, 120), np.int8)
    d[0, :] = d[-1, :] = d[:, 0] = d[:, -1] = 100
    return save_map(OccupancyGrid(d, 0.05, (0.0, 0.0, 0.0)), directory / "room.yaml")


def load_app(name: str):
    """The app module behind ``jaxwheel-<name>`` (jaxwheel.apps.<name>)."""
    return importlib.import_module(f"jaxwheel.apps.{name}")


def compose_app(config_name: str, overrides: list[str]):
    register_configs()
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        return compose(config_name=config_name, overrides=overrides)
