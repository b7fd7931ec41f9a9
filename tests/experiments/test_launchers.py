"""Sweeps through every launcher, for real: the same 2 x 2 sweep (seed x an RPP parameter, one
short episode per job) through joblib, Ray (a local instance the launcher starts on 127.0.0.1
and stops) and submitit's local executor (Slurm's code path without a cluster) gives the same
outcomes; joblib's run is interrupted after half its jobs and resumed; bad input is one line.

Each sweep is a subprocess CLI run (the launchers are what is under test); jobs are RPP with the
planar LiDAR and the true pose (tests/experiments/_sim_apps.FAST's sensing), one episode each."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from _sim_apps import FAST, small_world

from jaxwheel.sweeps import failure_summary, job_threads, thread_env

SIM = [o for o in FAST if o.startswith("sim.")]
SWEEP = ["seed=0,1", "controller.lookahead_dist=0.4,0.6"]
JOBS = [str(i) for i in range(4)]
# What an episode's outcome is (not how long the host took: solve and wall times vary).
OUTCOME_KEYS = ("name", "seed", "outcome", "sim_time_s", "control_steps", "path_length_m",
                "min_clearance_m", "goal_position_error_m", "goal_heading_error_rad", "rms_jerk",
                "final_pose")
METRICS = "[success,collision,time_to_goal_s,path_length_m]"


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    root = tmp_path_factory.mktemp("launchers")
    small_world(root)
    (root / "one.json").write_text(json.dumps([
        {"name": "room_0", "map": "room.yaml", "start": [0.8, 1.5, 0.0],
         "goal": [1.6, 1.5, 0.0], "goal_tolerance": {"position_m": 0.3}}]))
    return root


def sweep_cmd(world: Path, launcher: str, sweep_dir: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "jaxwheel.apps.evaluate", "-m", "suite=one.json",
            "controller=rpp", "progress=false", "viz.figures=false", *SIM, *SWEEP,
            f"hydra/launcher={launcher}", f"hydra.sweep.dir={sweep_dir}", *extra]


def run_sweep(world: Path, launcher: str, sweep_dir: Path, *extra: str):
    # Ray's driver folds log lines that differ only in numbers ("[repeated 3x across
    # cluster]"), which would hide the workers' own lines the thread test reads.
    env = {**os.environ, "RAY_DEDUP_LOGS": "0"}
    proc = subprocess.run(sweep_cmd(world, launcher, sweep_dir, *extra), capture_output=True,
                          text=True, timeout=900, cwd=world, env=env)
    assert proc.returncode == 0, proc.stderr[-4000:]
    return proc


def outcomes(sweep_dir: Path) -> dict:
    """job -> (its overrides, its episodes' outcomes): what must not depend on the launcher."""
    out = {}
    for job in JOBS:
        results = json.loads((sweep_dir / job / "results.json").read_text())
        assert results["partial"] is False
        overrides = [ln for ln in (sweep_dir / job / ".hydra" / "overrides.yaml").read_text()
                     .splitlines() if "resume=" not in ln]  # how it ran, not what
        episodes = [{k: e.get(k) for k in OUTCOME_KEYS} for e in results["episodes"]]
        out[job] = (overrides, episodes, results["aggregate"]["success_rate"])
    return out


@pytest.fixture(scope="module")
def joblib_resumed(world):
    """The joblib sweep, Ctrl-C'd once half its jobs are done, then re-submitted with
    resume=true; returns the sweep dir and each finished job's episodes.jsonl at the stop."""
    sweep = world / "joblib"
    cmd = sweep_cmd(world, "local", sweep, "hydra.launcher.n_jobs=1")
    first = subprocess.Popen(cmd, cwd=world, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True, start_new_session=True)
    deadline = time.monotonic() + 600
    while first.poll() is None and time.monotonic() < deadline:
        done = [j for j in JOBS if (sweep / j / "results.json").is_file()]
        if len(done) >= 2:
            os.killpg(first.pid, signal.SIGINT)  # Ctrl-C: the launcher and its worker
            break
        time.sleep(0.2)
    _, err = first.communicate(timeout=300)
    assert first.returncode == 130, err[-3000:]
    kept = {j: (sweep / j / "episodes.jsonl").read_bytes() for j in JOBS
            if (sweep / j / "results.json").is_file()
            and not json.loads((sweep / j / "results.json").read_text())["partial"]}
    assert 2 <= len(kept) < 4, (sorted(kept), err[-2000:])
    resumed = run_sweep(world, "local", sweep, "hydra.launcher.n_jobs=1", "resume=true")
    return sweep, kept, resumed.stderr


@pytest.fixture(scope="module")
def ray_sweep(world):
    sweep = world / "ray"
    proc = run_sweep(world, "ray", sweep, "hydra.launcher.num_cpus=2")
    return sweep, proc


@pytest.fixture(scope="module")
def submitit_sweep(world):
    sweep = world / "submitit"
    run_sweep(world, "submitit_local", sweep, "hydra.launcher.timeout_min=20")
    return sweep


def test_interrupted_sweep_resumes_only_what_is_missing(joblib_resumed):
    sweep, kept, _ = joblib_resumed
    for job, before in kept.items():
        # A finished job is not run again: its records are byte for byte the same.
        assert (sweep / job / "episodes.jsonl").read_bytes() == before
    for job in JOBS:
        assert (sweep / job / "episodes.jsonl").read_text().count("\n") == 1


def test_ray_sweep_equals_joblib(joblib_resumed, ray_sweep):
    sweep, proc = ray_sweep
    reference = outcomes(joblib_resumed[0])
    assert outcomes(sweep) == reference
    assert {v[2] for v in reference.values()} == {1.0}  # every job reached its goal
    assert "started a local Ray instance at 127.0.0.1:" in proc.stdout  # Hydra's log
    head = (sweep / ".ray" / "head.log").read_text()
    assert "received SIGTERM" in head or "shutting down" in head.lower()


def test_submitit_local_sweep_equals_joblib(joblib_resumed, submitit_sweep):
    assert outcomes(submitit_sweep) == outcomes(joblib_resumed[0])
    # Each job ran in its own submitit process (Slurm's code path): its logs are there.
    assert len(list((submitit_sweep / ".submitit").glob("*/*_result.pkl"))) == 4


def test_aggregate_app_pools_every_launcher_alike(joblib_resumed, ray_sweep, submitit_sweep):
    from _sim_apps import compose_app

    from jaxwheel.apps import aggregate

    tables = []
    for sweep in (joblib_resumed[0], ray_sweep[0], submitit_sweep):
        cfg = compose_app("aggregate", [f"dir={sweep}", "plots=false", f"metrics={METRICS}",
                                        "bootstrap.resamples=200"])
        tables.append(aggregate.run(cfg)["groups"])
    assert tables[0] == tables[1] == tables[2]
    assert len(tables[0]) == 2  # the two lookahead values, seeds pooled


# ------------------------------------------------------------------ threads, bad input
def test_job_threads_come_from_the_launchers_resources():
    assert job_threads({}) == 1
    assert job_threads({"SLURM_CPUS_PER_TASK": "4"}) == 4
    assert job_threads({"JAXWHEEL_THREADS": "2", "SLURM_CPUS_PER_TASK": "4"}) == 2
    env = thread_env(3, xla_flags="--xla_foo=1 --xla_cpu_multi_thread_eigen=false "
                                  "intra_op_parallelism_threads=1")
    assert env["XLA_FLAGS"].split() == ["--xla_foo=1", "--xla_cpu_multi_thread_eigen=false",
                                        "intra_op_parallelism_threads=3"]
    assert env["OMP_NUM_THREADS"] == env["JAXWHEEL_THREADS"] == env["NPROC"] == "3"


def test_ray_jobs_run_with_the_threads_of_their_cpus(ray_sweep):
    """Each Ray worker started with cpus_per_job's thread variables (here 1); the options
    for 2 CPUs a job ask Ray for 2 CPUs and give the worker 2 threads."""
    _, proc = ray_sweep
    said = [ln for ln in proc.stdout.splitlines() if "worker pid" in ln]
    assert len(said) == 4, proc.stdout[-3000:]
    for line in said:
        assert "JAXWHEEL_THREADS=1," in line
        assert "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1" in line
    from hydra_plugins.jaxwheel_ray_launcher.ray_launcher import RayLauncherConf, task_options

    options = task_options(RayLauncherConf(cpus_per_job=2))
    assert options["num_cpus"] == 2
    assert options["runtime_env"]["env_vars"]["JAXWHEEL_THREADS"] == "2"
    assert "intra_op_parallelism_threads=2" in options["runtime_env"]["env_vars"]["XLA_FLAGS"]


def test_ray_launcher_without_ray_names_the_extra(world, tmp_path):
    """hydra/launcher=ray where Ray is not installed: one line naming the extra, status 2."""
    blocker = tmp_path / "no_ray"
    (blocker / "ray").mkdir(parents=True)
    (blocker / "ray" / "__init__.py").write_text("raise ImportError('No module named ray')\n")
    env = {**os.environ, "PYTHONPATH": f"{blocker}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    proc = subprocess.run(sweep_cmd(world, "ray", tmp_path / "sweep"), capture_output=True,
                          text=True, timeout=300, cwd=world, env=env)
    assert proc.returncode == 2, proc.stderr[-3000:]
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert lines == ["error: hydra/launcher=ray needs Ray, which is not installed: "
                     "pip install 'jaxwheel[ray]'"], lines
    assert not (tmp_path / "sweep").exists()


def test_a_sweep_whose_jobs_all_fail_exits_1_with_a_summary(world, tmp_path):
    sweep = tmp_path / "failing"
    proc = subprocess.run(
        [sys.executable, "-m", "jaxwheel.apps.evaluate", "-m", "suite=missing_a.json,missing_b.json",
         "controller=rpp", "hydra/launcher=basic", f"hydra.sweep.dir={sweep}"],
        capture_output=True, text=True, timeout=300, cwd=world)
    assert proc.returncode == 1, proc.stderr[-3000:]
    tail = proc.stderr.strip().splitlines()[-3:]
    assert tail[0] == f"error: 2 of 2 jobs of the sweep in {sweep} failed:", tail
    assert tail[1].startswith("  job 0: suite: no suite named 'missing_a.json'"), tail
    assert tail[2].startswith("  job 1: suite: no suite named 'missing_b.json'"), tail
    assert failure_summary(sweep, 2) == tail


def test_cluster_launchers_and_the_barn_preset_compose():
    from hydra import compose, initialize_config_dir

    from jaxwheel.config import CONFIG_DIR, register_configs

    register_configs()
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        slurm = compose("evaluate", ["hydra/launcher=slurm", "suite=public"],
                        return_hydra_config=True).hydra.launcher
        ray = compose("evaluate", ["hydra/launcher=ray", "suite=public"],
                      return_hydra_config=True).hydra.launcher
        barn = compose("evaluate", ["+experiment=barn_cluster", "hydra/launcher=ray"],
                       return_hydra_config=True)
    assert slurm._target_.endswith("SlurmLauncher") and slurm.cpus_per_task == 1
    assert "setup" not in slurm or not slurm.setup  # threads come from SLURM_CPUS_PER_TASK
    assert ray._target_.endswith("jaxwheel_ray_launcher.ray_launcher.RayLauncher")
    assert ray.address == "local" and ray.cpus_per_job == 1
    assert barn.hydra.launcher._target_ == ray._target_  # the command line picks the launcher
    assert barn.suite.endswith("barn300.json") and barn.seeds == 1
    assert str(barn.hydra.sweeper.params.seed) == "0,1,2"
    assert len(str(barn.hydra.sweeper.params.controller).split(",")) == 5
