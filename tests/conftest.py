"""Shared test set-up: headless plots, modest hypothesis budgets, paths to the shipped maps."""

import os
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")
# Share XLA compilations between the test process and the apps, notebooks and bridge processes it
# starts (same programs, compiled once per machine); JAXWHEEL_JAX_CACHE=off disables it.
_cache = os.environ.get("JAXWHEEL_JAX_CACHE", os.path.expanduser("~/.cache/jaxwheel/jax"))
if _cache != "off":
    os.makedirs(_cache, exist_ok=True)
    os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", _cache)
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")  # as the apps

# One XLA thread per process, as every app sets (jaxwheel.config.set_thread_env) and the export
# records in its artifact: XLA_FLAGS are part of the compilation cache's key, so with the same
# flags the tests' in-process loads of an exported artifact hit its cache instead of compiling
# again (14.5 s -> 1.1 s a load, measured), and the apps they start share the tests' entries.
from jaxwheel.config import set_thread_env  # noqa: E402

set_thread_env(1)

import pytest  # noqa: E402
from hypothesis import HealthCheck, settings  # noqa: E402

settings.register_profile(
    "jaxwheel",
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
# CI (.ci/run) runs the same examples every time (a red CI must be reproducible); locally each
# run draws new ones, and the .hypothesis database replays any failure found.
settings.register_profile("ci", parent=settings.get_profile("jaxwheel"), derandomize=True,
                          database=None, print_blob=True)
settings.load_profile(os.environ.get("JAXWHEEL_HYPOTHESIS_PROFILE", "jaxwheel"))

from jaxwheel.data import DATA_DIR, data_path  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def repo_dir() -> Path:
    return REPO


@pytest.fixture(scope="session")
def shared_maps() -> Path:
    """The real ROS maps shipped in jaxwheel/data/maps (missing data fails, never skips)."""
    return data_path("maps")


@pytest.fixture(scope="session")
def data_dir() -> Path:
    return DATA_DIR


# The longest test files first (measured, `pytest --durations=0`, summed per file): with
# `--dist loadfile` the two workers then finish together instead of one running a long file
# alone at the end (the notebooks, collected last, took ~70 s). Other files keep their order.
LONGEST_FIRST = (
    "tests/sim/test_episode.py", "tests/test_notebooks.py", "tests/bridge/test_export.py",
    "tests/control/test_mpc.py", "tests/experiments/test_readme.py", "tests/control/test_cost.py",
    "tests/robot/test_robot_kinematics.py", "tests/bridge/test_shutdown.py",
    "tests/experiments/test_tune_weights.py", "tests/control/test_ipopt.py",
)


def pytest_collection_modifyitems(session, config, items):
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}

    def key(item):
        path = Path(str(item.fspath)).resolve().relative_to(REPO).as_posix()
        return rank.get(path, len(rank))

    items.sort(key=key)  # stable: the order within a file and among the rest is kept
