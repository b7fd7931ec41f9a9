"""Hydra plumbing: every schema registers, YAML defaults validate, bad values name their field."""

import dataclasses
import os
import subprocess
import sys
import typing

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from jaxwheel.config import (
    CONFIG_DIR,
    config_int,
    register_configs,
    run_app,
    schemas,
    to_object,
)
from jaxwheel.errors import ConfigError


def compose_app(config_name: str, overrides: list[str]):
    """As tests/experiments/_sim_apps.py: an app's config composed in-process."""
    register_configs()
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        return compose(config_name=config_name, overrides=overrides)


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


def _section(group: str, *path: str) -> type:
    """The dataclass of a (nested) section of a schema: _section("planner", "smoothing")."""
    schema = schemas()[group]
    for name in path:
        hint = typing.get_type_hints(schema)[name]
        schema = typing.get_args(hint)[0] if typing.get_origin(hint) is list else hint
    return schema


# One typo per schema (key of schemas()): (overrides, node, typed key, section path, near match).
UNKNOWN_KEYS = {
    "robot": (["+robot.v_maxx=1"], "robot", "robot.v_maxx", (), "v_max"),
    "map": (["+map.pth=x.yaml"], "map", "map.pth", (), "path"),
    "planner": (["+planner.smoothing.iteration=9"], "planner", "planner.smoothing.iteration",
                ("smoothing",), "iterations"),
    "controller": (["+controller.weights.gama=1"], "controller", "controller.weights.gama",
                   ("weights",), "gamma"),
    "sim": (["sim.disturbances=[{x_min: 1, x_max: 2}]", "+sim.disturbances.0.perod_s=2"], "sim",
            "sim.disturbances[0].perod_s", ("disturbances",), "period_s"),
    "controller/teb": (["controller=teb", "+controller.n_pose=3"], "controller",
                       "controller.n_pose", (), "n_poses"),
    "controller/dwa": (["controller=dwa", "+controller.sim_tim=1"], "controller",
                       "controller.sim_tim", (), "sim_time"),
    "controller/rpp": (["controller=rpp", "+controller.lookahed_dist=1"], "controller",
                       "controller.lookahed_dist", (), "lookahead_dist"),
    "controller/mppi": (["controller=mppi", "+controller.foo=1"], "controller",
                        "controller.foo", (), None),
    "controller/ipopt_mpc": (["controller=ipopt_mpc", "+controller.ipopt.time_limit=1"],
                             "controller", "controller.ipopt.time_limit", ("ipopt",),
                             "time_limit_s"),
}


def test_every_schema_has_an_unknown_key_case():
    assert set(UNKNOWN_KEYS) == set(schemas())


@pytest.mark.parametrize("group", sorted(UNKNOWN_KEYS))
def test_unknown_key_added_with_plus_is_an_error_naming_it(group):
    # Hydra's +key=value adds a key even under a dataclass node; OmegaConf.to_object would set it
    # as a stray attribute nobody reads: a typo would run with the key silently unused.
    overrides, node, key, path, near = UNKNOWN_KEYS[group]
    cfg = compose_app("navigate", overrides)
    with pytest.raises(ConfigError) as info:
        to_object(cfg[node], group)
    message = str(info.value)
    assert message.startswith(f"{key}: unknown key;"), message
    valid = message.split("valid keys: ")[1].split(", ")
    assert sorted(valid) == sorted(f.name for f in dataclasses.fields(_section(group, *path)))
    if near is not None:
        assert f"did you mean {near}" in message and valid[0] == near


def test_unknown_weight_from_python_is_a_config_error():
    from jaxwheel.control import ControllerConfig

    with pytest.raises(ConfigError, match=r"^weights\.gama: unknown key; did you mean gamma\?"):
        ControllerConfig(weights={"gama": 1.0})
    assert ControllerConfig(weights={"gamma": 2.0}).weights.gamma == 2.0


def test_cli_unknown_key_is_one_error_line_and_exit_2(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "jaxwheel.apps.navigate", "+controller.weights.gama=1",
         f"hydra.run.dir={tmp_path}/run"],
        capture_output=True, text=True, timeout=120, cwd=tmp_path,
    )
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip().splitlines() == [
        "error: controller.weights.gama: unknown key; did you mean gamma? valid keys: gamma, "
        "lambda_, beta, via_heading, heading, omega, rate_v, rate_w, terminal, terminal_heading, "
        "obstacle, state_bounds, moving_obstacle"]


@pytest.mark.parametrize("value, expected", [
    ("abc", "seed: must be an integer >= 0, got 'abc'"),
    (2.5, "seed: must be an integer >= 0, got 2.5"),
    (True, "seed: must be an integer >= 0, got True"),
    (-1, "seed: must be an integer >= 0, got -1"),
])
def test_config_int_names_the_key_and_expected_type(value, expected):
    with pytest.raises(ConfigError) as info:
        config_int(OmegaConf.create({"seed": value}), "seed", minimum=0)
    assert str(info.value) == expected
    assert config_int(OmegaConf.create({"seed": 3}), "seed", minimum=0) == 3
    assert config_int(OmegaConf.create({"limit": None}), "limit", 1, optional=True) is None
    with pytest.raises(ConfigError, match=r"^limit: missing mandatory value"):
        config_int(OmegaConf.create({"limit": "???"}), "limit", 1)


def _run_app_error(capsys, main, cfg) -> str:
    with pytest.raises(SystemExit) as info:
        run_app(main)(cfg)
    assert info.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), lines
    return lines[0]


@pytest.mark.parametrize("config, override, expected", [
    ("navigate", "seed=abc", "error: seed: must be an integer >= 0, got 'abc'"),
    ("navigate", "goals=5", "error: goals: must be a list of [x, y, theta] poses, got 5"),
    ("navigate", "goals=[[1,2,3],[1,2]]", "error: goals[1]: must be [x, y, theta], got [1, 2]"),
    ("navigate", "goal=[1,2]", "error: goal: must be [x, y, theta], got [1, 2]"),
    ("navigate", "start=abc", "error: start: must be [x, y, theta], got 'abc'"),
    ("evaluate", "seeds=0", "error: seeds: must be an integer >= 1, got 0"),
    ("evaluate", "limit=x", "error: limit: must be an integer >= 1 or null, got 'x'"),
])
def test_bad_top_level_values_are_one_line_before_the_app_runs(capsys, config, override, expected):
    ran = []
    assert _run_app_error(capsys, ran.append, compose_app(config, [override])) == expected
    assert ran == []  # rejected before the app's own code


@pytest.mark.parametrize("override", ["goals=[]", "goals=[[1,2,3]]", "seed=4", "limit=null"])
def test_good_top_level_values_pass(override):
    ran = []
    run_app(ran.append)(compose_app("evaluate", [override]))
    assert len(ran) == 1


def test_missing_mandatory_value_is_one_line_naming_the_key(capsys):
    # Wherever an app first reads a ??? value (OmegaConf's MissingMandatoryValue).
    cfg = compose_app("evaluate", [])
    line = _run_app_error(capsys, lambda c: str(c.suite), cfg)
    assert line.startswith("error: suite: missing mandatory value") and "suite=" in line
    cfg = compose_app("navigate", ["~scenario", "+extra=???"])
    line = _run_app_error(capsys, lambda c: c.extra + 1, cfg)
    assert line == ("error: extra: missing mandatory value (??? in the config); give "
                    "extra=<value> on the command line, or set it in a config file")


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


@pytest.mark.parametrize("override, old, new", [
    ("controller.n_iters=10", "controller.n_iters", "controller.solver.n_iters"),
    ("controller.via_method=decoupled", "controller.via_method", "controller.via.method"),
    ("controller.goal_tolerance_xy=0.1", "controller.goal_tolerance_xy",
     "controller.goal.tolerance_xy"),
    ("+controller.max_recovery_cycles=3", "controller.max_recovery_cycles",
     "controller.recovery.max_cycles"),
])
def test_old_flat_controller_key_names_its_new_key(override, old, new):
    # Hydra admits the key at the top of the controller node (not struct), so that the schema's
    # key check, not Hydra's "not in struct", reports it.
    cfg = compose_app("navigate", [override])
    with pytest.raises(ConfigError) as info:
        to_object(cfg.controller, "controller")
    assert str(info.value) == f"{old}: moved to {new}"


def test_old_flat_key_in_a_users_controller_file(tmp_path):
    (tmp_path / "controller").mkdir()
    (tmp_path / "controller" / "mine.yaml").write_text(
        "defaults:\n  - base_controller\n  - _self_\n\nhorizon: 20\nsafety_margin: 0.1\n")
    cfg = compose_app("navigate", [f"hydra.searchpath=[file://{tmp_path}]", "controller=mine"])
    with pytest.raises(ConfigError, match=r"^controller\.safety_margin: moved to "
                                          r"controller\.safety\.margin$"):
        to_object(cfg.controller, "controller")


def test_every_old_key_moved_to_an_existing_field():
    from jaxwheel.control.config import OLD_KEYS, ControllerConfig

    names = {f.name for f in dataclasses.fields(ControllerConfig)}
    for old, new in OLD_KEYS.items():
        assert old not in names
        section, _, key = new.partition(".")
        assert key in {f.name for f in dataclasses.fields(_section("controller", section))}, new


def test_old_flat_key_in_a_plain_section_is_named_too():
    # The bench's and cross-check's ipopt.controller section (not a Hydra group).
    from jaxwheel.control.config import ControllerConfig
    from jaxwheel.control.problems import config_section

    with pytest.raises(ConfigError, match=r"^ipopt\.controller\.n_samples: moved to "
                                          r"ipopt\.controller\.solver\.n_samples$"):
        config_section({"n_samples": 8}, ControllerConfig, "ipopt.controller")
