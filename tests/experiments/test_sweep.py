"""Sweep presets and launchers: the experiment configs compose, joblib workers get the thread
limits before jax is imported (Ray and submitit sweeps: test_launchers.py)."""

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from jaxwheel.config import CONFIG_DIR, register_configs
from jaxwheel.sim.suite import load_suite

EXPERIMENTS = sorted(p.stem for p in (Path(CONFIG_DIR) / "experiment").glob("*.yaml"))


def _compose(overrides):
    register_configs()
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        return compose(config_name="evaluate", overrides=overrides, return_hydra_config=True)


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_experiment_presets_compose(name):
    cfg = _compose([f"+experiment={name}"])
    assert cfg.hydra.launcher._target_.endswith("JoblibLauncher")
    assert cfg.hydra.launcher.n_jobs == 2
    params = cfg.hydra.sweeper.params
    assert params, f"{name}: no sweep parameters"
    # Every swept value composes into a config the schemas accept.
    from jaxwheel.config import to_object
    from jaxwheel.sim.app import resolve_config_path

    for key, values in params.items():
        for value in _split_choices(str(values)):
            job = _compose([f"+experiment={name}", f"{key}={value}"])
            to_object(job.controller, _controller_schema(job.controller.name))
            assert job.suite and load_suite(resolve_config_path(job.suite))


def _controller_schema(name: str) -> str:
    from jaxwheel.config import schemas

    return f"controller/{name}" if f"controller/{name}" in schemas() else "controller"


def _split_choices(text: str) -> list[str]:
    """Top-level comma split of a Hydra choice sweep ("[0.5],[0.25,0.5]" -> two lists)."""
    out, depth, cur = [], 0, ""
    for ch in text:
        depth += (ch == "[") - (ch == "]")
        if ch == "," and depth == 0:
            out.append(cur)
            cur = ""
        else:
            cur += ch
    return [*out, cur]


def test_gamma_sweep_is_5_values_on_6_scenarios():
    cfg = _compose(["+experiment=gamma_sweep"])
    gammas = _split_choices(str(cfg.hydra.sweeper.params["controller.weights.gamma"]))
    assert [float(g) for g in gammas] == [0, 0.5, 1, 2, 5]
    assert cfg.seeds == 3
    from jaxwheel.sim.app import resolve_config_path

    specs = load_suite(resolve_config_path(cfg.suite))
    assert len(specs) == 6 and not any(s.error for s in specs)
    assert all(Path(s.map_path).is_file() for s in specs)


PROBE = textwrap.dedent('''
    import json, os, sys
    from jaxwheel.config import set_thread_env
    set_thread_env(1)
    import hydra

    @hydra.main(version_base="1.3", config_path=".", config_name="probe")
    def main(cfg):
        jax_before = "jax" in sys.modules
        import jax.numpy as jnp
        out = {"pid": os.getpid(), "jax_imported_before_task": jax_before,
               "XLA_FLAGS": os.environ.get("XLA_FLAGS", ""),
               "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS"),
               "sum": float(jnp.arange(4.0).sum()), "x": cfg.x}
        with open("probe.json", "w") as fh:
            json.dump(out, fh)

    if __name__ == "__main__":
        print("parent", os.getpid(), flush=True)
        main()
''')


def _probe_app(tmp_path: Path, launcher: str) -> Path:
    (tmp_path / "probe.py").write_text(PROBE)
    (tmp_path / "probe.yaml").write_text(textwrap.dedent(f'''
        defaults:
          - override hydra/launcher: {launcher}
          - _self_
        x: 0
        hydra:
          searchpath: [file://{CONFIG_DIR}]
          sweep: {{dir: {tmp_path}/multirun, subdir: "${{hydra.job.num}}"}}
          job: {{chdir: true}}
    '''))
    return tmp_path / "probe.py"


def _run_probe(tmp_path, launcher, extra=()):
    app = _probe_app(tmp_path, launcher)
    proc = subprocess.run([sys.executable, str(app), "-m", "x=1,2", *extra],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    parent = int(next(ln.split()[1] for ln in proc.stdout.splitlines() if ln.startswith("parent")))
    jobs = [json.loads((tmp_path / "multirun" / str(i) / "probe.json").read_text())
            for i in range(2)]
    return parent, jobs


def test_joblib_workers_get_thread_limits_before_jax(tmp_path):
    parent, jobs = _run_probe(tmp_path, "local")
    assert sorted(j["x"] for j in jobs) == [1, 2]
    for job in jobs:
        assert job["pid"] != parent  # ran in a loky worker process
        assert not job["jax_imported_before_task"]
        assert "intra_op_parallelism_threads=1" in job["XLA_FLAGS"]
        assert "--xla_cpu_multi_thread_eigen=false" in job["XLA_FLAGS"]
        assert job["OMP_NUM_THREADS"] == "1"
        assert job["sum"] == 6.0


def test_a_resubmitted_sweep_resumes_each_job_and_shows_progress(tmp_path):
    """Each job of a sweep is a crash-safe evaluate run in its own subdirectory: the same
    sweep re-submitted into a fixed hydra.sweep.dir is refused without resume=true and
    skips every recorded episode with it. Off a terminal each job reports one line per
    episode. (The basic launcher: one process; joblib's workers run the same job code.)"""
    from _sim_apps import small_world

    small_world(tmp_path)
    (tmp_path / "two.json").write_text(json.dumps([
        *({"name": f"room_{i}", "map": "room.yaml", "start": [0.8, 1.5, 0.0],
           "goal": [1.6 + 0.4 * i, 1.5, 0.0], "goal_tolerance": {"position_m": 0.3}}
          for i in range(2)),
        {"name": "no_map", "map": "missing.yaml", "start": [0, 0, 0], "goal": [1, 0, 0]}]))
    sweep = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "jaxwheel.apps.evaluate", "-m", "suite=two.json",
           "controller=rpp", "seed=0,5", "hydra/launcher=basic", f"hydra.sweep.dir={sweep}"]

    def submit(*extra):
        return subprocess.run([*cmd, *extra], capture_output=True, text=True, timeout=300,
                              cwd=tmp_path)

    first = submit()
    # Every job ran all its episodes; the error episode in each fails the sweep at its end.
    assert first.returncode == 1, first.stderr[-3000:]
    assert "[job 0] 1/3 episodes, last: room_0 seed 0 reached" in first.stderr
    assert "[job 1] 3/3 episodes, last: no_map seed 5 error" in first.stderr
    assert first.stderr.strip().splitlines()[-1].startswith("error: jobs 0, 1 of the sweep")
    recorded = {job: (sweep / job / "episodes.jsonl").read_text() for job in ("0", "1")}
    assert all(text.count("\n") == 3 for text in recorded.values())

    refused = submit()
    assert refused.returncode == 2
    err = [ln for ln in refused.stderr.splitlines() if ln.strip()]
    assert len(err) == 1 and str(sweep) in err[0] and "resume=true" in err[0], err

    resumed = submit("resume=true", "keep_going=true")
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    for job in ("0", "1"):
        assert f"[job {job}] resuming: 3 of 3 episodes already" in resumed.stderr
        assert (sweep / job / "episodes.jsonl").read_text() == recorded[job]
        assert json.loads((sweep / job / "results.json").read_text())["partial"] is False
