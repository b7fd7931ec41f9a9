"""Run a suite of episodes in one process (compiled functions shared), print a table.

    jaxwheel-evaluate suite=public seeds=3               # a shipped suite, or suite=/abs/suite.json
    jaxwheel-evaluate suite=public only=[office_1,lab_2] # chosen entries
    jaxwheel-evaluate suite=public hydra.run.dir=<dir> resume=true   # continue a stopped run

Crash-safe: each finished episode is appended to ``episodes.jsonl`` in the run directory at once
(flushed, fsynced); ``results.json`` {"episodes": [summary, ...], "aggregate": {...},
"partial": false, "provenance": {...}} is rebuilt from it at the end, and on Ctrl-C (SIGINT) or
SIGTERM with ``"partial": true`` (exit status 130 / 143). ``resume=true`` into the same directory
skips the episodes already recorded (key: suite entry name, seed, config hash without the run
keys of ``jaxwheel.sim.app.RUN_KEYS``). Without it, a directory that holds another run's
results is refused.

A bad entry (missing map, start in collision, NaN, ...) or a crash in one episode becomes an
``error`` episode (traceback in ``errors/<name>_seed<k>.log``) and the others go on; error
episodes are not scored, and the run exits with status 1 if there are any unless
``keep_going=true``. Every episode that does not reach its goal gets its figures and summary in
``episodes/<name>_seed<k>/`` (every episode with ``viz.all=true``); re-run one with
``jaxwheel-navigate suite=<suite> only=<name> seed=<k>`` and the same overrides.
"""

import sys

from jaxwheel.config import set_thread_env
from jaxwheel.sweeps import job_threads

# XLA/BLAS threads per process before jax is imported: the CPUs the launcher gave this job
# (JAXWHEEL_THREADS, SLURM_CPUS_PER_TASK; default 1), so sweep jobs do not fight over the cores.
set_thread_env(job_threads())

from pathlib import Path  # noqa: E402

import hydra  # noqa: E402
from hydra.core.hydra_config import HydraConfig  # noqa: E402
from hydra.experimental.callback import Callback  # noqa: E402
from omegaconf import DictConfig, OmegaConf  # noqa: E402

from jaxwheel.config import register_configs, run_app  # noqa: E402
from jaxwheel.errors import exit_on_interrupt  # noqa: E402
from jaxwheel.provenance import config_hash  # noqa: E402
from jaxwheel.sim.episode_store import Interrupted, signals_raise_interrupted  # noqa: E402
from jaxwheel.sweeps import failure_summary, sweep_job_guard  # noqa: E402

register_configs()


class EpisodesFailed(Exception):
    """Some episodes are ``error`` (exit status 1 unless keep_going=true); ``results`` were
    written all the same."""

    exit_code = 1

    def __init__(self, message: str, results: dict):
        super().__init__(message)
        self.results = results


def run(cfg: DictConfig, out_dir: str | None = None) -> dict:
    """The app without Hydra's decorator (tests call it with a composed config).

    Raises :class:`Interrupted` after writing a partial results.json, and
    :class:`EpisodesFailed` after writing the results when episodes are ``error``."""
    from jaxwheel.sim.app import (
        build_navigator,
        failure_outputs,
        format_table,
        resolve_suite_path,
        suite_jobs,
    )
    from jaxwheel.sim.episode_store import EpisodeStore

    suite = resolve_suite_path(OmegaConf.select(cfg, "suite", default=None))
    jobs = suite_jobs(suite, int(cfg.seeds), int(cfg.seed), cfg.only, cfg.limit)
    out_dir = out_dir or HydraConfig.get().runtime.output_dir
    hashed = hashed_config(cfg, suite)
    store = EpisodeStore.open(out_dir, config_hash(hashed), resume=bool(cfg.resume))
    try:
        run_store(cfg, store, jobs, build_navigator(cfg), failure_outputs(
            out_dir, cfg, every=bool(cfg.viz.all)), hashed)
    finally:
        store.close()
    results = finish(store, jobs, hashed, partial=False)
    print(format_table(results["episodes"]))
    print(f"results: {store.run_dir / 'results.json'}", flush=True)
    errors = results["aggregate"]["error"]
    if errors and not cfg.keep_going:
        raise EpisodesFailed(
            f"{errors} of {len(results['episodes'])} episodes are errors (not scored); "
            f"tracebacks in {store.run_dir / 'errors'}/ (keep_going=true exits 0)", results)
    return results


def run_store(cfg: DictConfig, store, jobs, nav, write_outputs, hashed) -> None:
    """The episodes not yet in ``store``; on SIGINT/SIGTERM a partial results.json, then
    :class:`Interrupted` again."""
    from jaxwheel.sim.app import run_jobs

    with signals_raise_interrupted():
        try:
            run_jobs(nav, jobs, store=store, progress=bool(cfg.progress), job=sweep_job(),
                     write_outputs=write_outputs)
        except Interrupted as exc:
            finish(store, jobs, hashed, partial=True)
            again = (f"hydra.run.dir={store.run_dir}" if sweep_job() is None else
                     f"the same sweep and hydra.sweep.dir={store.run_dir.parent}")
            print(f"interrupted ({exc}): {len(store.records)} of {len(jobs)} episodes are in "
                  f"{store.path}, results.json is partial; continue with {again} resume=true",
                  file=sys.stderr, flush=True)
            raise


def finish(store, jobs, hashed: DictConfig, partial: bool) -> dict:
    """results.json rebuilt from the store's records (this configuration's episodes)."""
    from jaxwheel.io.records import write_json
    from jaxwheel.provenance import provenance
    from jaxwheel.sim.app import build_results

    results = build_results(store.reload(), jobs, partial, provenance=provenance(hashed))
    write_json(store.run_dir / "results.json", results)
    return results


def hashed_config(cfg: DictConfig, suite_path: str) -> DictConfig:
    """The config without its run keys (how to run, not what), the suite as a resolved path:
    its hash keys the episodes of a run directory."""
    from jaxwheel.sim.app import RUN_KEYS

    keep = [k for k in cfg if k not in RUN_KEYS]
    hashed = OmegaConf.masked_copy(cfg, keep)
    hashed.suite = suite_path
    return hashed


def sweep_job() -> int | None:
    """The job number inside a Hydra multirun (progress lines say which job), else None."""
    from hydra.types import RunMode

    if not HydraConfig.initialized() or HydraConfig.get().mode != RunMode.MULTIRUN:
        return None
    return int(HydraConfig.get().job.num)


@hydra.main(version_base="1.3", config_path="pkg://jaxwheel.configs", config_name="evaluate")
@sweep_job_guard  # a failed sweep job is recorded and reported at the sweep's end
@run_app
def hydra_main(cfg: DictConfig) -> dict:
    from jaxwheel.sim.app import enable_compilation_cache, quiet_jax_logging

    quiet_jax_logging()
    enable_compilation_cache()
    try:
        return run(cfg)["aggregate"]
    except Interrupted as exc:
        sys.exit(exc.exit_code)
    except EpisodesFailed as exc:
        print(f"error: {exc}", file=sys.stderr, flush=True)
        if sweep_job() is None:
            sys.exit(exc.exit_code)
        return exc.results["aggregate"]  # the sweep goes on; SweepErrors exits 1 at its end


class SweepErrors(Callback):
    """Hydra callback: after a sweep, status 1 and a summary when any job failed (its
    job_error.txt, jaxwheel.sweeps) or has ``error`` episodes (unless keep_going=true)."""

    def on_multirun_end(self, config: DictConfig, **kwargs) -> None:
        sweep = Path(str(config.hydra.sweep.dir))
        lines = failure_summary(sweep, n_jobs=len(list(sweep.glob("*/.hydra"))) or None)
        if OmegaConf.select(config, "keep_going", default=False):
            lines = [ln for ln in lines if "error episodes" not in ln]
        if lines:
            print("\n".join(lines), file=sys.stderr, flush=True)
            sys.exit(EpisodesFailed.exit_code)


def main() -> None:
    """The console script. A Ctrl-C of a sweep reaches the launching process too (its jobs
    write their partial results themselves): one line and status 130, not a traceback."""
    exit_on_interrupt(hydra_main, "the sweep's jobs keep what they recorded; re-submit it "
                                  "with the same hydra.sweep.dir and resume=true")


if __name__ == "__main__":
    main()
