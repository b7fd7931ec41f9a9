"""Generate narrow scenarios (doors, side doors, corner doors, desk gaps) with feasibility proofs.

    jaxwheel-generate-narrow                                   # 48 scenarios -> outputs/generate_narrow/<run id>/
    jaxwheel-generate-narrow narrow.per_family=3 narrow.seed=7 out=/tmp/narrow
    jaxwheel-generate-narrow suite=<repo>/jaxwheel/configs/suites/narrow48.json \\
        maps=<repo>/jaxwheel/data/narrow                      # the committed suite

Writes each scenario's map (ROS map YAML + lossless PNG) into ``maps`` and a suite JSON
(``suite``: the format of jaxwheel.sim.suite, plus each entry's family, parameters, rasterised
clear width, feasibility proof and expected outcome) that ``jaxwheel-evaluate suite=<path>``
runs. Same configuration, same files (:mod:`jaxwheel.sim.narrow`).
"""

from __future__ import annotations

from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from jaxwheel.config import check_known_keys, register_configs, run_app, to_object
from jaxwheel.errors import ConfigError, exit_on_interrupt
from jaxwheel.sim.narrow import NarrowConfig, generate, write_suite

register_configs()


def narrow_config(node) -> NarrowConfig:
    """The ``narrow`` section as a validated :class:`~jaxwheel.sim.narrow.NarrowConfig`."""
    check_known_keys(node, NarrowConfig, "narrow")
    try:
        return OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(NarrowConfig), node))
    except OmegaConfBaseException as exc:  # a wrong type: name the key, one line
        key = getattr(exc, "full_key", None)
        message = str(getattr(exc, "msg", exc)).splitlines()[0]
        raise ConfigError(f"narrow{'.' + key if key else ''}: {message}") from None


def run(cfg: DictConfig, out_dir: str | None = None) -> dict:
    """The app without Hydra's decorator (tests call it with a composed config)."""
    narrow = narrow_config(cfg.narrow)
    robot = to_object(cfg.robot, "robot")
    out = Path(cfg.out or out_dir or hydra.core.hydra_config.HydraConfig.get().runtime.output_dir)
    suite = Path(cfg.suite) if cfg.suite else out / "suite.json"
    maps = Path(cfg.maps) if cfg.maps else out / "maps"
    scenarios = generate(narrow, robot)
    path = write_suite(scenarios, suite, maps, narrow)
    rows = {}
    for s in scenarios:
        rows.setdefault(s.family, [0, 0])[0 if s.feasible else 1] += 1
        length = f"{s.proof.path_length_m:.2f} m" if s.feasible else "-"
        print(f"{s.name}: clear {s.clear_width_m:.2f} m (needs {s.required_width_m:.3f}), "
              f"{s.proof.status}, proof {length}, expect {s.expected_outcome}", flush=True)
    for family, (ok, no) in rows.items():
        print(f"{family}: {ok} feasible, {no} infeasible")
    print(f"suite: {path} ({len(scenarios)} scenarios, maps in {maps})")
    return {"suite": str(path), "maps": str(maps), "scenarios": len(scenarios),
            "feasible": sum(s.feasible for s in scenarios)}


@hydra.main(version_base="1.3", config_path="pkg://jaxwheel.configs",
            config_name="generate_narrow")
@run_app
def hydra_main(cfg: DictConfig) -> dict:
    return run(cfg)


def main() -> None:
    """The console script. Scenarios are generated in memory and written at the end (the suite
    JSON last), so a Ctrl-C while generating leaves no files."""
    exit_on_interrupt(hydra_main, "no suite written")


if __name__ == "__main__":
    main()
