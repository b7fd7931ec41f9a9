"""Hydra sweeps on Ray (``hydra/launcher=ray``; extra ``ray``): one Ray task per sweep job.

Why our own launcher and not hydra-ray-launcher: that plugin (1.2.2, the last release) pins
``cloudpickle<3`` and pulls ``ray[default]`` and boto3, so next to the joblib launcher pip has
to downgrade joblib (1.6 needs cloudpickle>=3) and installs ~70 more packages (measured in
docs/experiments.md). This one uses only Ray's public API (``ray.init``, ``ray.remote``,
``ray.get``, ``ray.cancel``) and Ray's own serialiser.

- ``address: local`` starts a private one-node Ray instance on 127.0.0.1 (``ray start --head
  --block`` as a child process, every port chosen up front, stopped by its process id at the
  sweep's end); ``auto`` joins the cluster this node belongs to (``ray start`` was run),
  ``ray://host:10001`` a remote one. Not ``ray.init()``'s own local instance: it leaves the
  dashboard agent's port to a file the raylet waits ~15 s for, and on a loaded machine the agent
  (a Python process) starts later and the raylet aborts (seen here at load 16). On a cluster the sweep directory must be on a filesystem every node shares (the
  jobs write their episodes there, as on Slurm).
- Each job asks for ``cpus_per_job`` CPUs (and ``memory_gb``); its worker process starts with
  the XLA/BLAS thread variables for that many threads (a Ray runtime_env), so jobs packed onto a
  node do not oversubscribe it. Workers are reused by later jobs with the same environment (the
  interpreter, jax and compiled programs stay loaded).
- A job whose app fails is recorded by the app itself (jaxwheel.sweeps.sweep_job_guard); a job
  whose worker or node dies is recorded here the same way, so the sweep's end reports every
  failure and exits 1. Re-submit with ``resume=true`` to run only the missing episodes.
"""

import logging
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

from hydra.core.config_store import ConfigStore
from hydra.core.hydra_config import HydraConfig
from hydra.core.singleton import Singleton
from hydra.core.utils import (
    JobReturn,
    JobStatus,
    configure_log,
    filter_overrides,
    run_job,
    setup_globals,
)
from hydra.plugins.launcher import Launcher
from hydra.types import HydraContext, TaskFunction
from omegaconf import DictConfig, open_dict

# No `from __future__ import annotations` here: Hydra's plugin scan runs this module without
# registering it in sys.modules, where dataclasses look string annotations up.

log = logging.getLogger(__name__)
EXTRA_HINT = "pip install 'jaxwheel[ray]'"


@dataclass
class RayLauncherConf:
    _target_: str = "hydra_plugins.jaxwheel_ray_launcher.ray_launcher.RayLauncher"
    address: str = "local"  # local: a new one-node instance; auto: this node's cluster; ray://h:p
    num_cpus: Optional[int] = None  # noqa: UP045 (OmegaConf: no X | Y) CPUs of a local instance (null = all of this machine)
    cpus_per_job: int = 1  # Ray CPUs per job = its XLA/BLAS threads
    memory_gb: Optional[float] = None  # noqa: UP045 Ray memory per job (GB) for packing; null = not reserved
    start_timeout_s: float = 300.0  # how long a local instance may take to come up


ConfigStore.instance().store(group="hydra/launcher", name="jaxwheel_ray",
                             node=RayLauncherConf, provider="jaxwheel")


def import_ray():
    """Ray, or one line naming the extra and status 2 (the same exit as a user mistake)."""
    try:
        import ray
    except ImportError:
        print(f"error: hydra/launcher=ray needs Ray, which is not installed: {EXTRA_HINT}",
              file=sys.stderr, flush=True)
        sys.exit(2)
    return ray


class RayLauncher(Launcher):
    def __init__(self, **params: Any) -> None:
        self.params = RayLauncherConf(**{k: v for k, v in params.items() if k != "_target_"})
        if int(self.params.cpus_per_job) < 1:
            print(f"error: hydra.launcher.cpus_per_job={self.params.cpus_per_job}: expected a "
                  "whole number of CPUs >= 1", file=sys.stderr, flush=True)
            sys.exit(2)
        self.config: DictConfig | None = None
        self.task_function: TaskFunction | None = None
        self.hydra_context: HydraContext | None = None

    def setup(self, *, hydra_context: HydraContext, task_function: TaskFunction,
              config: DictConfig) -> None:
        import_ray()  # before the sweep directory exists: a missing extra is one line
        self.config, self.task_function, self.hydra_context = config, task_function, hydra_context

    def launch(self, job_overrides, initial_job_idx: int) -> list[JobReturn]:
        ray = import_ray()
        setup_globals()
        configure_log(self.config.hydra.hydra_logging, self.config.hydra.verbose)
        config = absolute_sweep_dir(self.config)
        Path(str(config.hydra.sweep.dir)).mkdir(parents=True, exist_ok=True)
        head = connect(ray, self.params, Path(str(config.hydra.sweep.dir)) / ".ray")
        try:
            return self._run(ray, config, job_overrides, initial_job_idx)
        finally:
            ray.shutdown()
            if head is not None:
                stop_head(head)

    def _run(self, ray, config: DictConfig, job_overrides, initial_job_idx: int):
        task = ray.remote(run_sweep_job).options(**task_options(self.params))
        log.info(f"Ray ({self.params.address}, {self.params.cpus_per_job} CPU a job) is "
                 f"launching {len(job_overrides)} jobs, sweep output dir: {config.hydra.sweep.dir}")
        jobs = []
        for offset, overrides in enumerate(job_overrides):
            idx = initial_job_idx + offset
            log.info(f"\t#{idx} : {' '.join(filter_overrides(overrides))}")
            sweep_config = job_config(self.hydra_context, config, list(overrides), idx)
            ref = task.remote(self.hydra_context, sweep_config, self.task_function,
                              Singleton.get_state())
            jobs.append((ref, sweep_config))
        try:
            return [collect(ray, ref, sweep_config) for ref, sweep_config in jobs]
        except KeyboardInterrupt:
            for ref, _ in jobs:
                ray.cancel(ref)
            raise


def connect(ray, params: RayLauncherConf, log_dir: Path) -> subprocess.Popen | None:
    """ray.init for ``address``; the head process when this launcher started it."""
    if params.address != "local":
        ray.init(address=params.address, log_to_driver=True)
        return None
    head, address = start_head(params, log_dir)
    deadline = time.monotonic() + float(params.start_timeout_s)
    for var, value in QUIET_HEAD_ENV.items():  # this driver's side of the metrics export
        os.environ.setdefault(var, value)
    while True:
        try:  # this driver on the loopback address too (not the host's own)
            ray.init(address=address, log_to_driver=True, _node_ip_address="127.0.0.1")
            return head
        except ConnectionError:
            if head.poll() is not None or time.monotonic() > deadline:
                stop_head(head)
                raise RuntimeError(f"the local Ray instance did not start (see "
                                   f"{log_dir / 'head.log'})") from None
            time.sleep(1.0)


# A sweep's instance needs no metrics export (its agent retries and warns on a busy host).
QUIET_HEAD_ENV = {"RAY_enable_metrics_collection": "0", "RAY_USAGE_STATS_ENABLED": "0"}


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def start_head(params: RayLauncherConf, log_dir: Path) -> tuple[subprocess.Popen, str]:
    """``ray start --head --block`` on 127.0.0.1 with every port given (no port files to wait
    for); its own process group, so stopping it cannot reach the launcher."""
    ports = {name: free_port() for name in (
        "port", "node-manager-port", "object-manager-port", "dashboard-agent-grpc-port",
        "dashboard-agent-listen-port", "runtime-env-agent-port", "metrics-export-port")}
    cmd = [sys.executable, "-m", "ray.scripts.scripts", "start", "--head", "--block",
           "--node-ip-address=127.0.0.1", "--include-dashboard=false", "--disable-usage-stats",
           *(f"--{name}={port}" for name, port in ports.items())]
    if params.num_cpus is not None:
        cmd.append(f"--num-cpus={int(params.num_cpus)}")
    log_dir.mkdir(parents=True, exist_ok=True)
    with open(log_dir / "head.log", "ab") as log_file:
        head = subprocess.Popen(cmd, stdout=log_file, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True,
                                env={**os.environ, **QUIET_HEAD_ENV})
    log.info(f"started a local Ray instance at 127.0.0.1:{ports['port']} (pid {head.pid})")
    return head, f"127.0.0.1:{ports['port']}"


def stop_head(head: subprocess.Popen) -> None:
    """SIGTERM: ``ray start --block`` then stops the processes it started; SIGKILL to its
    process group if it has not within a minute."""
    if head.poll() is None:
        head.send_signal(signal.SIGTERM)
        try:
            head.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(head.pid, signal.SIGKILL)
            head.wait()


def task_options(params: RayLauncherConf) -> dict[str, Any]:
    from jaxwheel.sweeps import thread_env

    options: dict[str, Any] = {
        "num_cpus": int(params.cpus_per_job), "max_retries": 0,
        "runtime_env": {"env_vars": thread_env(int(params.cpus_per_job))}}
    if params.memory_gb:
        options["memory"] = int(float(params.memory_gb) * 2**30)
    return options


def absolute_sweep_dir(config: DictConfig) -> DictConfig:
    """The sweep directory made absolute against the launching directory: a worker's working
    directory is not the launcher's."""
    config = config.copy()
    with open_dict(config):
        config.hydra.sweep.dir = os.path.abspath(str(config.hydra.sweep.dir))
    return config


def job_config(hydra_context: HydraContext, config: DictConfig, overrides: list[str],
               idx: int) -> DictConfig:
    sweep_config = hydra_context.config_loader.load_sweep_config(config, overrides)
    with open_dict(sweep_config):
        sweep_config.hydra.job.id = f"{sweep_config.hydra.job.name}_{idx}"
        sweep_config.hydra.job.num = idx
    return sweep_config


def job_dir(sweep_config: DictConfig) -> Path:
    return Path(str(sweep_config.hydra.sweep.dir)) / str(sweep_config.hydra.sweep.subdir)


def run_sweep_job(hydra_context: HydraContext, sweep_config: DictConfig,
                  task_function: TaskFunction, singleton_state: dict) -> JobReturn:
    """One sweep job in a Ray worker, as Hydra's own launchers run one (run_job), from the
    launching directory when this node has it (relative paths in the overrides)."""
    setup_globals()
    Singleton.set_state(singleton_state)
    launch_cwd = str(sweep_config.hydra.runtime.cwd)
    if os.path.isdir(launch_cwd):
        os.chdir(launch_cwd)
    HydraConfig.instance().set_config(sweep_config)
    print(f"[job {sweep_config.hydra.job.num}] worker pid {os.getpid()}, "
          f"JAXWHEEL_THREADS={os.environ.get('JAXWHEEL_THREADS')}, "
          f"XLA_FLAGS={os.environ.get('XLA_FLAGS', '')}", flush=True)
    return run_job(hydra_context=hydra_context, task_function=task_function,
                   config=sweep_config, job_dir_key="hydra.sweep.dir",
                   job_subdir_key="hydra.sweep.subdir")


def collect(ray, ref, sweep_config: DictConfig) -> JobReturn:
    """The job's JobReturn; a lost worker or node is recorded in the job's directory and
    returned as a finished job whose value says so (the sweep's end reports it)."""
    try:
        return ray.get(ref)
    except ray.exceptions.RayError as exc:
        from jaxwheel.sweeps import record_job_error

        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        line = (f"lost ({type(exc).__name__}: {first}); re-submit with resume=true to run "
                "its missing episodes")
        record_job_error(job_dir(sweep_config), line)
        print(f"error: [job {sweep_config.hydra.job.num}] {line}", file=sys.stderr, flush=True)
        ret = JobReturn(overrides=list(sweep_config.hydra.overrides.task), cfg=sweep_config,
                        hydra_cfg=sweep_config, working_dir=str(job_dir(sweep_config)),
                        task_name=str(sweep_config.hydra.job.name), status=JobStatus.COMPLETED)
        ret.return_value = {"job_error": line}
        return ret
