"""Run one closed-loop episode.

    python experiments/navigate.py scenario=paper_corridor
    python experiments/navigate.py map.path=/abs/world.yaml start=[x,y,theta] goal=[x,y,theta] seed=3
    jaxwheel-navigate suite=public only=office_1 seed=2   # one suite episode, under its rules

Writes summary.json, trajectory.csv, figures, an optional animation (viz.animate=true) and a
rosbag2 (MCAP) log into the Hydra run directory and prints a one-line result.
"""

import os
from pathlib import Path

from jaxwheel.config import set_thread_env

# XLA/BLAS threads per process (JAXWHEEL_THREADS, default 1) before jax is imported, so Hydra
# multirun jobs (joblib) do not fight over the cores.
set_thread_env(int(os.environ.get("JAXWHEEL_THREADS", "1")))

import hydra  # noqa: E402
from hydra.core.hydra_config import HydraConfig  # noqa: E402
from omegaconf import DictConfig, OmegaConf  # noqa: E402

from jaxwheel.config import register_configs, run_app  # noqa: E402
from jaxwheel.errors import exit_on_interrupt  # noqa: E402

register_configs()


def run(cfg: DictConfig, out_dir: str | None = None) -> dict:
    """The app without Hydra's decorator (tests call it with a composed config)."""
    from jaxwheel.run_dir import check_run_dir
    from jaxwheel.sim.app import build_navigator, result_line, write_episode_outputs

    if out_dir is None and HydraConfig.initialized():
        out_dir = HydraConfig.get().runtime.output_dir
    if out_dir is not None:  # before the run, not after it
        check_run_dir(out_dir, None)
    nav = build_navigator(cfg)
    if _given(cfg, "suite"):
        record = run_suite_episode(cfg, nav)
    else:
        record = run_config_episode(cfg, nav)
    out_dir = out_dir or HydraConfig.get().runtime.output_dir
    write_episode_outputs(record, out_dir, cfg)
    print(result_line(record.summary, out_dir), flush=True)
    return record.summary.to_dict()


def run_config_episode(cfg: DictConfig, nav):
    """The episode the config describes (scenario, or map.path/start/goal)."""
    from jaxwheel.sim.app import episode_from_config, load_world, resolve_config_path, tolerance_for

    spec = episode_from_config(cfg)
    grid = load_world(spec.map_path)
    return nav.run(
        grid, spec.start, spec.goals, name=spec.name, seed=int(cfg.seed),
        map_path=resolve_config_path(str(spec.map_path)), goal_tolerance=tolerance_for(nav.sim, {}),
        objects3d=spec.objects3d,
    )


def run_suite_episode(cfg: DictConfig, nav):
    """``suite=<name> only=<episode>``: that entry under the suite's own goal tolerance and
    time limit, as evaluate runs it (same seed -> the same episode)."""
    from jaxwheel.errors import ConfigError
    from jaxwheel.sim.app import parse_only, resolve_suite_path, simulate_spec, suite_jobs

    suite = resolve_suite_path(cfg.suite)
    only = parse_only(cfg.only) if _given(cfg, "only") else None
    if not only or len(only) != 1:
        raise ConfigError(f"only: give one episode of suite {cfg.suite}, e.g. only=<name> "
                          f"(got {only})")
    (spec, seed), = suite_jobs(suite, 1, int(cfg.seed), only)
    return simulate_spec(nav, spec, seed)


def _given(cfg: DictConfig, key: str) -> bool:
    return key in cfg and not OmegaConf.is_missing(cfg, key) and cfg[key] is not None


@hydra.main(version_base="1.3", config_path="pkg://jaxwheel.configs", config_name="navigate")
@run_app
def hydra_main(cfg: DictConfig) -> dict:
    from jaxwheel.sim.app import enable_compilation_cache, quiet_jax_logging

    quiet_jax_logging()
    enable_compilation_cache()
    name_after_map(cfg, HydraConfig.get().overrides.task)
    return run(cfg)


def name_after_map(cfg: DictConfig, overrides) -> None:
    """``map.path=...`` on the command line without ``name=`` or ``scenario=``: the episode is
    named after the map file, not after the default scenario (paper_corridor) it replaced."""
    keys = {str(o).split("=", 1)[0].lstrip("+~") for o in overrides}
    if "map.path" in keys and not keys & {"name", "scenario"}:
        cfg.name = Path(str(cfg.map.path)).stem


def main() -> None:
    """The console script: a Ctrl-C ends the episode with one line and status 130, not a
    traceback (the run directory keeps what was written before it: navigate.log)."""
    exit_on_interrupt(hydra_main, "the episode was not finished; no summary written")


if __name__ == "__main__":
    main()
