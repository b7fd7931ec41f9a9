"""WheelchairParams: documented defaults, the YAML configs, and validation naming the field."""

import math
from dataclasses import asdict, replace
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from jaxwheel.errors import ConfigError
from jaxwheel.robot import WheelchairParams, footprint_circles
from jaxwheel.robot.params import CONFIG_SCHEMAS

CONFIGS = Path(__file__).resolve().parents[2] / "configs" / "robot"


def load_robot_yaml(name):
    raw = OmegaConf.load(CONFIGS / f"{name}.yaml")
    assert list(raw.pop("defaults")) == ["base_robot", "_self_"]
    merged = OmegaConf.merge(OmegaConf.structured(WheelchairParams), raw)
    return OmegaConf.to_object(merged)


def test_schema_registration():
    assert CONFIG_SCHEMAS == {"robot": WheelchairParams}


def test_defaults_are_the_paper_and_reference_values():
    p = WheelchairParams()
    assert (p.v_min, p.v_max, p.w_min, p.w_max) == (-0.2, 0.4, -0.2, 0.2)
    assert p.length == pytest.approx(0.985) and p.width == pytest.approx(0.554)
    assert (p.wheel_radius, p.tread, p.height) == (0.1325, 0.496, 0.945)


def test_whill_yaml_equals_defaults():
    assert load_robot_yaml("whill_c2") == WheelchairParams()


def test_jackal_yaml_is_barn():
    p = load_robot_yaml("jackal")
    assert p.name == "jackal"
    assert (p.footprint_x_min, p.footprint_x_max, p.footprint_half_width) == (-0.21, 0.21, 0.165)
    assert p.footprint_padding == 0.1 and p.v_max == 0.5 and p.w_max == 1.57
    centres, radius = footprint_circles(p)
    assert radius == pytest.approx(math.hypot(0.62 / 4, 0.53 / 2))


def test_yaml_overrides_are_validated():
    raw = OmegaConf.create({"v_min": 0.5})
    with pytest.raises(ConfigError, match="v_min"):
        OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(WheelchairParams), raw))


BAD = [
    ("footprint_half_width", -0.1, "footprint_half_width"),
    ("footprint_half_width", 0.0, "footprint_half_width"),
    ("footprint_padding", -0.01, "footprint_padding"),
    ("footprint_x_min", 0.8, "footprint_x_min: must be < footprint_x_max"),
    ("height", -1.0, "height"),
    ("v_min", 0.5, "v_min: must be <= v_max, got 0.5 > 0.4"),
    ("v_min", 0.1, "v_min: must be <= 0"),
    ("v_max", 0.0, "v_max"),
    ("w_min", 0.3, "w_min: must be <= w_max"),
    ("w_max", 0.0, "w_max"),
    ("a_max", 0.0, "a_max"),
    ("alpha_max", -1.0, "alpha_max"),
    ("wheel_radius", 0.0, "wheel_radius"),
    ("tread", -0.5, "tread"),
    ("n_footprint_circles", 0, "n_footprint_circles"),
    ("lidar_z", math.nan, "lidar_z: must be finite"),
    ("v_max", math.inf, "v_max: must be finite"),
    ("tread", "wide", "tread: must be a number"),
    ("name", "", "name"),
]


@pytest.mark.parametrize(("field", "value", "message"), BAD)
def test_bad_values_name_the_field(field, value, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(")):
        replace(WheelchairParams(), **{field: value})


def test_all_fields_round_trip_through_omegaconf():
    p = WheelchairParams(footprint_padding=0.05, n_footprint_circles=6)
    node = OmegaConf.structured(p)
    assert OmegaConf.to_object(node) == p
    assert set(asdict(p)) == set(node.keys())


@pytest.fixture(scope="module")
def hydra_robot_dir(tmp_path_factory):
    """A primary config pulling only the robot group from configs/ (others may be absent)."""
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(group="robot", name="base_robot", node=WheelchairParams)
    folder = tmp_path_factory.mktemp("hydra")
    (folder / "robot_only.yaml").write_text(
        "defaults:\n  - robot: whill_c2\n  - _self_\n"
        f"hydra:\n  searchpath:\n    - file://{CONFIGS.parent}\n"
    )
    return folder


@pytest.mark.parametrize("name", ["whill_c2", "jackal"])
def test_hydra_composes_the_robot_configs(hydra_robot_dir, name):
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(hydra_robot_dir), version_base="1.3"):
        cfg = compose(config_name="robot_only", overrides=[f"robot={name}", "robot.a_max=0.7"])
    params = OmegaConf.to_object(cfg.robot)
    assert isinstance(params, WheelchairParams)
    assert params == replace(load_robot_yaml(name), a_max=0.7)
    assert hash(params) == hash(replace(params))  # usable as a static jit argument
