"""Hydra plumbing: every schema registers, YAML defaults validate, bad values name their field."""

import os
import subprocess
import sys

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from jaxwheel.config import CONFIG_DIR, register_configs, schemas, to_object
from jaxwheel.errors import ConfigError


def test_every_group_has_a_schema_and_registers():
    register_configs()
    groups = schemas()
    assert {"robot", "map", "planner", "controller", "sim"} <= set(groups)


@pytest.mark.parametrize("group", ["robot", "planner", "controller", "sim"])
def test_composed_defaults_validate(group):
    register_configs()
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        cfg = compose(config_name="config")
    obj = to_object(cfg[group], group)
    assert isinstance(obj, schemas()[group])


def test_bad_robot_value_names_the_field():
    node = OmegaConf.create({"v_min": 0.5, "v_max": 0.4})
    with pytest.raises(ConfigError, match="v_min"):
        to_object(node, "robot")


def test_bad_nested_value_names_its_whole_key():
    # A nested section's own check names only its field; to_object adds the sections, once.
    with pytest.raises(ConfigError, match=r"^sim\.lidar\.backend: must be"):
        to_object(OmegaConf.create({"lidar": {"backend": "cuda"}}), "sim")
    with pytest.raises(ConfigError, match=r"^sim\.mapper\.backend: must be"):
        to_object(OmegaConf.create({"mapper": {"backend": "cuda"}}), "sim")
    with pytest.raises(ConfigError, match=r"^controller\.weights\.gamma: must be"):
        to_object(OmegaConf.create({"weights": {"gamma": -1.0}}), "controller")
    with pytest.raises(ConfigError, match=r"^controller\.horizon: must be"):
        to_object(OmegaConf.create({"horizon": 1}), "controller")


def test_wrong_type_is_a_config_error():
    node = OmegaConf.create({"v_max": "fast"})
    with pytest.raises(ConfigError, match="v_max"):
        to_object(node, "robot")


def test_cli_bad_override_exits_nonzero_with_one_line(repo_dir):
    proc = subprocess.run(
        [sys.executable, str(repo_dir / "experiments" / "bench.py"), "sections=[nonexistent]"],
        capture_output=True, text=True, timeout=120, cwd=repo_dir,
    )
    assert proc.returncode != 0
    assert "nonexistent" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_set_thread_env_gives_xla_one_runtime_thread(tmp_path):
    # XLA:CPU sizes its runtime pool from NPROC (the XLA_FLAGS alone do not limit it): a fresh
    # process after set_thread_env(1) runs its programs on a single tf_XLAEigen thread.
    import textwrap

    probe = textwrap.dedent('''
        import os
        from jaxwheel.config import set_thread_env
        set_thread_env(1)
        import jax, jax.numpy as jnp
        jax.block_until_ready(jax.jit(lambda x: jnp.sin(x) @ x.T)(jnp.ones((256, 256))))
        names = []
        for tid in os.listdir("/proc/self/task"):
            with open(f"/proc/self/task/{tid}/comm") as f:
                names.append(f.read().strip())
        print(sum(n.startswith("tf_XLAEigen") for n in names), os.environ["NPROC"])
    ''')
    env = {k: v for k, v in os.environ.items() if k not in ("NPROC", "JAXWHEEL_THREADS")}
    out = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True,
                         check=True, cwd=tmp_path)
    assert out.stdout.split() == ["1", "1"]
