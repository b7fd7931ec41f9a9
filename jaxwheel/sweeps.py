"""Sweep jobs on any launcher (joblib, Ray, Slurm/submitit): threads, failed jobs, the summary.

Threads: a job's XLA/BLAS pools get the CPUs its launcher gave it (:func:`job_threads`, read
from the environment before jax is imported: the apps call ``set_thread_env(job_threads())`` at
import), so jobs packed onto one node do not oversubscribe it.

Failed jobs: a sweep job whose app raises (a bad swept value, a crash) records one line in
``<job dir>/job_error.txt`` (:func:`record_job_error`) and returns instead of ending the sweep;
a launcher that loses a job's process (a killed node) records it the same way. At the sweep's
end :func:`sweep_failures` gathers those lines and the jobs with ``error`` episodes, and the app's
callback exits 1 with that summary. The files live in the sweep directory, which on a cluster
is on the shared filesystem every job writes to already.
"""

from __future__ import annotations

import functools
import json
import os
import sys
import traceback
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

JOB_ERROR_FILE = "job_error.txt"
# Where a launcher says how many CPUs a job has, in order: ours (the Ray launcher sets it from
# cpus_per_job; a user may set it for joblib/submitit_local), then Slurm's allocation.
THREAD_ENV_VARS = ("JAXWHEEL_THREADS", "SLURM_CPUS_PER_TASK")


def job_threads(environ: Mapping[str, str] = os.environ) -> int:
    """The CPUs this process was given (>= 1); 1 when no launcher said."""
    for var in THREAD_ENV_VARS:
        value = environ.get(var, "").strip()
        if value:
            try:
                threads = int(value)
            except ValueError:
                from jaxwheel.errors import ConfigError

                raise ConfigError(f"environment variable {var}={value!r}: expected a whole "
                                  "number of CPUs (>= 1)") from None
            return max(1, threads)
    return 1


def thread_env(threads: int, xla_flags: str | None = None) -> dict[str, str]:
    """Environment for a job process with ``threads`` CPUs (set before its interpreter starts,
    so jax, numba and BLAS read it at import). ``xla_flags``: the launching process's
    XLA_FLAGS, whose thread flags are replaced (set_thread_env keeps flags already there)."""
    threads = max(1, int(threads))
    flags = os.environ.get("XLA_FLAGS", "") if xla_flags is None else xla_flags
    kept = [f for f in flags.split() if not f.lstrip("-").startswith(
        ("xla_cpu_multi_thread_eigen", "intra_op_parallelism_threads"))]
    kept += ["--xla_cpu_multi_thread_eigen=false", f"intra_op_parallelism_threads={threads}"]
    env = {var: str(threads) for var in ("JAXWHEEL_THREADS", "OMP_NUM_THREADS", "NPROC",
                                          "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                                          "NUMBA_NUM_THREADS")}
    return {**env, "XLA_FLAGS": " ".join(kept)}


def record_job_error(job_dir: str | os.PathLike, message: str) -> Path:
    """One line saying why the job failed, in its directory (the sweep's summary reads it)."""
    path = Path(job_dir) / JOB_ERROR_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(" ".join(str(message).split()) + "\n")
    return path


def clear_job_error(job_dir: str | os.PathLike) -> None:
    """A re-submitted job starts without the failure of its previous attempt."""
    (Path(job_dir) / JOB_ERROR_FILE).unlink(missing_ok=True)


def sweep_job_guard(task: Callable[[Any], Any]) -> Callable[[Any], Any]:
    """Wrap a Hydra task function (outside ``run_app``): inside a multirun a job that fails
    (a user mistake's status 2, or an exception) records why in its directory, says so in one
    line and returns ``{"job_error": line}``, so the other jobs run and the sweep's end reports
    them all. Interrupts and other exits pass through; single runs are unchanged."""

    @functools.wraps(task)
    def wrapper(cfg):
        job_dir = _multirun_job_dir()
        if job_dir is None:
            return task(cfg)
        clear_job_error(job_dir)
        try:
            return task(cfg)
        except SystemExit as exc:
            message = getattr(exc, "message", None)
            if message is None:  # an interrupt's 130/143, or a deliberate exit: not a failure
                raise
            return _failed(job_dir, message)
        except Exception as exc:  # noqa: BLE001 - recorded with its traceback, then reported
            log = Path(job_dir) / "job_error.log"
            log.write_text(traceback.format_exc())
            return _failed(job_dir, f"{type(exc).__name__}: {exc} (traceback in {log})")

    return wrapper


def _failed(job_dir: str, message: str) -> dict[str, str]:
    path = record_job_error(job_dir, message)
    line = path.read_text().strip()
    print(f"error: [job {Path(job_dir).name}] {line}", file=sys.stderr, flush=True)
    return {"job_error": line}


def _multirun_job_dir() -> str | None:
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    if not HydraConfig.initialized() or HydraConfig.get().mode != RunMode.MULTIRUN:
        return None
    return str(HydraConfig.get().runtime.output_dir)


def sweep_failures(sweep_dir: str | os.PathLike) -> tuple[dict[str, str], list[str]]:
    """(failed jobs: job -> its one line, jobs with error episodes) below ``sweep_dir``."""
    root = Path(sweep_dir)
    failed = {p.parent.name: p.read_text().strip() for p in sorted(root.glob(f"*/{JOB_ERROR_FILE}"))}
    with_errors = []
    for path in sorted(root.glob("*/results.json")):
        if path.parent.name in failed:
            continue
        try:
            aggregate = json.loads(path.read_text()).get("aggregate", {})
        except (OSError, json.JSONDecodeError):
            continue
        if aggregate.get("error"):
            with_errors.append(path.parent.name)
    return dict(sorted(failed.items(), key=_job_order)), sorted(with_errors, key=_job_key)


def _job_key(name: str):
    return (0, int(name), "") if name.isdigit() else (1, 0, name)


def _job_order(item):
    return _job_key(item[0])


def failure_summary(sweep_dir: str | os.PathLike, n_jobs: int | None = None) -> list[str]:
    """The summary's lines (none when every job ran cleanly)."""
    failed, with_errors = sweep_failures(sweep_dir)
    lines = []
    if failed:
        total = f" of {n_jobs}" if n_jobs else ""
        lines.append(f"error: {len(failed)}{total} jobs of the sweep in {sweep_dir} failed:")
        lines += [f"  job {job}: {text}" for job, text in failed.items()]
    if with_errors:
        lines.append(f"error: jobs {', '.join(with_errors)} of the sweep in {sweep_dir} have "
                     "error episodes (tracebacks in <job>/errors/; keep_going=true exits 0)")
    return lines
