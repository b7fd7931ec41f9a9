"""The paper's simulation experiment: 8 trials on paper_corridor per controller, Tables 1-2, Figs. 10-12.

    python experiments/paper_tables.py          # slerp_mpc, ipopt_mpc (ours, paper cost), teb
    python experiments/paper_tables.py controllers=[slerp_mpc,teb,dwa] trials=8
    python experiments/paper_tables.py +controller_overrides.slerp_mpc.horizon=20

Trial k (k = 1..trials) uses seed ``base_seed + k - 1`` for every controller: the seed draws the
initial pose (the scenario's start plus Gaussian noise, redrawn until the footprint is clear of
the walls) and the realisations of the simulator's sensor noise (LiDAR ranges, odometry, the
localiser), so trial k is the same test for each controller. All trials run in this process; each
controller's loop is built once (one compilation per controller).

Writes into the Hydra run directory: ``tables.md`` (one | Test | Result | Remark | table per
controller in the paper's layout, success rates, a summary next to the paper's reported numbers),
``<controller>/results.json`` (episode summaries, readable by ``experiments/aggregate.py``), and
the Fig. 10-12 style figures: ``fig10_test<a>_panels.png`` (orientation, x, y, v, w of test a),
``fig11_test<b>_trajectories.png`` (trajectories with heading arrows over the map, test b) and
``fig12_test<b>_panels.png``.
"""

import os
import sys

from jaxwheel.config import set_thread_env

set_thread_env(int(os.environ.get("JAXWHEEL_THREADS", "1")))  # before jax is imported

from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import hydra  # noqa: E402
import numpy as np  # noqa: E402
from omegaconf import DictConfig, OmegaConf  # noqa: E402

from jaxwheel.config import CONFIG_DIR, register_configs, run_app  # noqa: E402
from jaxwheel.errors import ConfigError  # noqa: E402

register_configs()

# The paper's reported results on this scenario (section 4.2, Tables 1 and 2).
PAPER_REPORTED = {"teb": (4, 8, "Table 1: 4 hits of the wall"),
                  "slerp_mpc": (5, 8, "Table 2: 3 pauses at a safe area, no collision"),
                  # the paper's own controller: its SLERP MPC, eq. (4)-(5), solved by Ipopt
                  "ipopt_mpc_paper": (5, 8, "Table 2: 3 pauses at a safe area, no collision")}
ROTATION_FOOTNOTE = "Before reaching the target, the wheelchair rotates significantly."


@dataclass
class Trial:
    """One row of a table."""

    test: int  # 1-based
    seed: int
    start: np.ndarray
    summary: dict[str, Any]
    excess_rotation_rad: float = 0.0


# ----------------------------------------------------------------------------- the tables
def result_and_remark(summary: dict[str, Any]) -> tuple[str, str]:
    """The paper's Result / Remark columns for an episode summary."""
    outcome = summary.get("outcome")
    message = str(summary.get("message") or "")
    if outcome == "reached":
        return "Success", "Reaching the target"
    if outcome == "safe_stop":
        return "Fail", "Pausing at the safe area"
    if outcome == "collision":
        return "Fail", "Hitting a person" if "person" in message else "Hitting the wall"
    if outcome == "timeout":
        return "Fail", "Time limit reached"
    return "Fail", f"Error: {message}" if message else "Error"


def _ran(trials: list[Trial]) -> list[Trial]:
    """Trials that ran: an ``error`` is an input error, not an outcome, so rates leave it out."""
    return [t for t in trials if t.summary.get("outcome") != "error"]


def success_text(trials: list[Trial]) -> str:
    """``k/n`` successes with the rate's Wilson 95% interval (:func:`jaxwheel.stats.rate_cell`)."""
    from jaxwheel.stats import rate_cell

    ran = _ran(trials)
    k = sum(t.summary.get("outcome") == "reached" for t in ran)
    return f"{k}/{len(ran)}: {rate_cell(k, len(ran))}"


def format_trial_table(controller: str, scenario: str, trials: list[Trial],
                       rotation_threshold_rad: float) -> str:
    """One controller's table in the paper's layout, plus its success rate and interval."""
    lines = [f"### {controller} on {scenario}", "", "| Test | Result | Remark |", "|---|---|---|"]
    starred = False
    for trial in trials:
        result, remark = result_and_remark(trial.summary)
        if result == "Success" and trial.excess_rotation_rad > rotation_threshold_rad:
            remark += " *"
            starred = True
        lines.append(f"| Test {trial.test} | {result} | {remark} |")
    n_err = len(trials) - len(_ran(trials))
    errors = f"; {n_err} error trial(s) left out" if n_err else ""
    lines += ["", f"Success rate: {success_text(trials)} (rate [95% Wilson interval] n = trials "
                  f"that ran{errors})"]
    if starred:
        lines += ["", f"\\* {ROTATION_FOOTNOTE} (it turned more than {rotation_threshold_rad:.2f} "
                      "rad beyond the global plan on the known map)"]
    return "\n".join(lines)


def format_summary(results: dict[str, list[Trial]]) -> str:
    """Success rate and failure modes per controller, with the paper's numbers where it has them.

    Success: k/n with the Wilson 95% interval over the trials that ran; time to goal: the mean
    over reached trials with a seeded BCa bootstrap interval (:mod:`jaxwheel.stats`)."""
    from jaxwheel.stats import bootstrap_ci, mean_cell, rate_cell

    lines = ["| Controller | Success [95% CI] | Hitting the wall | Pausing at the safe area | "
             "Timeout | Error | Mean time to goal [s] [95% CI] | Paper [95% CI] |",
             "|---|---|---|---|---|---|---|---|"]
    for name, trials in results.items():
        outcomes = [t.summary.get("outcome") for t in trials]
        times = [float(t.summary["sim_time_s"]) for t in trials if t.summary.get("outcome") == "reached"]
        paper = PAPER_REPORTED.get(name)
        paper_text = (f"{paper[0]}/{paper[1]}: {rate_cell(paper[0], paper[1])} ({paper[2]})"
                      if paper else "-")
        lines.append(
            f"| {name} | {success_text(trials)} | {outcomes.count('collision')} | "
            f"{outcomes.count('safe_stop')} | {outcomes.count('timeout')} | "
            f"{outcomes.count('error')} | {mean_cell(bootstrap_ci(times), '{:.1f}')} | "
            f"{paper_text} |")
    return "\n".join(lines)


def _outcome(trial: Trial) -> dict[str, Any]:
    return {"name": f"test{trial.test}", "seed": trial.seed,
            "outcome": trial.summary.get("outcome"), "sim_time_s": trial.summary.get("sim_time_s")}


def format_paired(results: dict[str, list[Trial]]) -> str:
    """Every controller against the first on the same tests: exact McNemar on success, Wilcoxon
    signed-rank on time to goal where both reached (:mod:`jaxwheel.stats`)."""
    from jaxwheel.stats import mcnemar_exact, pair_by_episode, wilcoxon_paired

    names = list(results)
    if len(names) < 2:
        return ""
    ref = names[0]
    lines = [f"Paired against {ref} (Test k is the same test for both):", "",
             f"| Controller | pairs n | only {ref} reached | only this reached | McNemar p | "
             "time pairs n | median Δ time [s] | Wilcoxon p |", "|---|---|---|---|---|---|---|---|"]
    for name in names[1:]:
        # Paired by (test, seed): Test k is the same start and noise for each controller.
        pairs = pair_by_episode([_outcome(t) for t in results[ref]],
                                [_outcome(t) for t in results[name]])
        ran = [(a, b) for a, b in pairs if "error" not in (a.get("outcome"), b.get("outcome"))]
        m = mcnemar_exact([a["outcome"] == "reached" for a, _ in ran],
                          [b["outcome"] == "reached" for _, b in ran])
        both = [(a, b) for a, b in ran if a["outcome"] == b["outcome"] == "reached"]
        w = wilcoxon_paired([float(a["sim_time_s"]) for a, _ in both],
                            [float(b["sim_time_s"]) for _, b in both])
        delta = f"{w.median_difference:+.1f}" if w.n else "-"
        lines.append(f"| {name} | {m.n} | {m.only_a} | {m.only_b} | {m.p_value:.3g} | {w.n} | "
                     f"{delta} | {w.p_value:.3g} |")
    lines += ["", "p = 1 when there is nothing to test (no discordant pairs or no pairs); with "
              "8 trials only large differences can reach p < 0.05."]
    return "\n".join(lines)


def step_percentiles(solve_ms) -> dict[str, float]:
    """p50 / p90 / p99 / max (ms) of one trial's controller step times (the record's
    ``solve_ms``: the whole ``compute`` call)."""
    x = np.asarray(solve_ms, float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {}
    return {**{f"p{p}": float(np.percentile(x, p)) for p in (50, 90, 99)},
            "max": float(np.max(x))}


def _over_trials(stats: list[dict], key: str) -> str:
    """``p50 / p90 / p99 / max`` over trials: the median of the trials' p50 and p90, the
    largest of their p99 and max."""
    rows = [s[key] for s in stats if s.get(key)]
    if not rows:
        return "-"
    med = [float(np.median([r[p] for r in rows])) for p in ("p50", "p90")]
    top = [max(r[p] for r in rows) for p in ("p99", "max")]
    return " / ".join(f"{v:.1f}" for v in med + top)


def format_solve_times(results: dict[str, list[Trial]]) -> str:
    """Step times of every controller and, for Ipopt controllers (``controller=ipopt_mpc``),
    its solves: how many failed (not solved or late) and the solve's CPU and wall time."""
    lines = ["| Controller | step ms p50 / p90 / p99 / max | Ipopt solves | failed (late) | "
             "Ipopt CPU ms p50 / p90 / p99 / max | wall ms p50 / p90 / p99 / max | "
             "iterations p50 / p99 | statuses |", "|---|---|---|---|---|---|---|---|"]
    for name, trials in results.items():
        steps = [{"s": t.summary.get("step_ms") or {}} for t in trials]
        ipopt = [t.summary["ipopt"] for t in trials if t.summary.get("ipopt", {}).get("solves")]
        row = [name, _over_trials(steps, "s")]
        if ipopt:
            statuses: dict[str, int] = {}
            for st in ipopt:
                for k, v in st["statuses"].items():
                    statuses[k] = statuses.get(k, 0) + v
            its = [st["iterations"] for st in ipopt]
            row += [str(sum(st["solves"] for st in ipopt)),
                    f"{sum(st['failed'] for st in ipopt)} ({sum(st['late'] for st in ipopt)})",
                    _over_trials(ipopt, "cpu_ms"), _over_trials(ipopt, "wall_ms"),
                    f"{np.median([i['p50'] for i in its]):.0f} / {max(i['p99'] for i in its):.0f}",
                    ", ".join(f"{k} {v}" for k, v in sorted(statuses.items()))]
        else:
            row += ["-"] * 6
        lines.append("| " + " | ".join(row) + " |")
    lines += ["", "Step: the controller's whole compute call per cycle; Ipopt: the solve "
              "(parameters, warm start, nlpsol), CPU time of the solving thread and wall time "
              "(a shared, loaded host inflates the wall time). p50/p90: median over trials, "
              "p99/max: the largest over trials."]
    return "\n".join(lines)


def format_document(scenario: str, results: dict[str, list[Trial]], cfg_text: str,
                    rotation_threshold_rad: float) -> str:
    parts = [f"# The paper's simulation experiment on {scenario}", "",
             "Trials share seeds across controllers (seed = initial-pose perturbation and sensor "
             "noise), so Test k is the same test for every controller. Our simulator is "
             "kinematic with actuator lag and sensor noise, not Gazebo.", "",
             format_summary(results), "", format_solve_times(results), ""]
    paired = format_paired(results)
    if paired:
        parts += [paired, ""]
    for name, trials in results.items():
        parts += [format_trial_table(name, scenario, trials, rotation_threshold_rad), ""]
    parts += ["Settings:", "", "```yaml", cfg_text.strip(), "```", ""]
    return "\n".join(parts)


# ----------------------------------------------------------------------------- the trials
def perturbed_start(start: np.ndarray, seed: int, xy_std: float, theta_std: float, grid,
                    robot, min_clearance: float, attempts: int = 200) -> np.ndarray:
    """The scenario's start plus N(0, std) noise, redrawn until the footprint keeps clearance."""
    from jaxwheel.sim.outcomes import wrap
    from jaxwheel.sim.worlds import footprint_clearance

    rng = np.random.default_rng(seed)
    for _ in range(attempts):
        pose = np.asarray(start, float) + rng.normal(0.0, [xy_std, xy_std, theta_std])
        pose[2] = float(wrap(pose[2]))
        if footprint_clearance(grid, pose, robot, search=min_clearance + 0.1) >= min_clearance:
            return pose
    raise ConfigError(
        f"initial_pose_noise: no start within {attempts} draws around {list(start)} keeps "
        f"{min_clearance} m clearance (seed {seed}); lower xy_std_m/theta_std_rad")


def total_rotation(theta: np.ndarray) -> float:
    """Sum of |heading change| along a pose sequence [rad]."""
    from jaxwheel.sim.outcomes import wrap

    theta = np.asarray(theta, float)
    return float(np.sum(np.abs(wrap(np.diff(theta))))) if theta.size > 1 else 0.0


def planned_rotation(grid, start, goal, robot, planner_cfg) -> float:
    """How much a chair following the global plan on the fully known map turns [rad]: the
    plan's heading changes plus the initial alignment from the start heading."""
    from jaxwheel.maps.costmap import inflate_costmap
    from jaxwheel.planning import plan
    from jaxwheel.sim.outcomes import wrap

    costmap = inflate_costmap(grid, robot, planner_cfg.costmap)
    poses = np.asarray(plan(costmap, start, goal, planner_cfg).poses, float)
    return total_rotation(poses[:, 2]) + abs(float(wrap(poses[0, 2] - start[2])))


def controller_config(name: str, extra: dict[str, Any] | None = None) -> DictConfig:
    """The composed ``controller=<name>`` group, with ``extra`` merged over it (schema-checked)."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    overrides = [f"controller={name}"]
    if GlobalHydra.instance().is_initialized():
        node = compose(config_name="paper_tables", overrides=overrides).controller
    else:
        with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
            node = compose(config_name="paper_tables", overrides=overrides).controller
    if extra:
        try:
            node = OmegaConf.merge(node, extra)
        except Exception as exc:  # OmegaConf's validation errors: name the field
            raise ConfigError(f"controller_overrides.{name}: {exc}") from None
    return node


# Keys that say how to run or show the experiment, not what it is: they leave the config hash
# (the resume key) unchanged, so a resumed run may add controllers or trials.
RUN_KEYS = ("controllers", "trials", "figures", "progress", "resume", "significant_rotation_rad",
            "tracking")
TRACE_ARRAYS = ("t", "pose_true", "velocity_true", "command")  # what Figs. 10-12 draw


def trial_entry(name: str, test: int) -> str:
    """The episode store's key of a trial (every controller runs the same seeds)."""
    return f"{name}/test{test}"


def run_trials(cfg: DictConfig, name: str, controller_cfg: DictConfig, grid, spec,
               starts: list[np.ndarray], planned: list[float], store, out: Path) -> list[Trial]:
    """Every trial of one controller in one Navigator (compiled once, only if a trial is left
    to run); a trial already in ``store`` (a resumed run) is read back, not run again.

    ``planned[k]``: the rotation of trial k's global plan on the known map (the footnote's
    reference). Each finished trial is recorded at once, its trajectory (for the figures) in
    ``<name>/trials/test<k>.npz``."""
    from jaxwheel.sim.episode_store import episode_key

    finished = {episode_key(r): r for r in store.records}
    trials, nav = [], None
    for k, start in enumerate(starts):
        test, seed = k + 1, int(cfg.base_seed) + k
        record = finished.get((trial_entry(name, test), seed, store.config_hash))
        if record is None:
            nav = nav or _navigator(cfg, controller_cfg)
            record = run_trial(nav, name, test, seed, start, planned[k], spec, store, out)
            if cfg.progress:
                result, remark = result_and_remark(record)
                print(f"  {name} test {test}: {result} ({remark}), "
                      f"{record['sim_time_s']:.1f} s", flush=True)
        trials.append(trial_from_record(record))
    return trials


def _navigator(cfg: DictConfig, controller_cfg: DictConfig):
    from jaxwheel.config import to_object
    from jaxwheel.sim.episode import Navigator

    return Navigator(to_object(cfg.robot, "robot"), to_object(cfg.sim, "sim"),
                     to_object(cfg.planner, "planner"), controller_cfg)


def run_trial(nav, name: str, test: int, seed: int, start: np.ndarray, planned: float, spec,
              store, out: Path) -> dict[str, Any]:
    """One trial (an exception in it: an ``error`` trial with its traceback), recorded."""
    from jaxwheel.sim.app import run_spec
    from jaxwheel.sim.suite import EpisodeSpec

    trial_spec = EpisodeSpec(name=f"{spec.name}_test{test}", map_path=spec.map_path,
                             start=np.asarray(start, float), goals=spec.goals)
    solve_log = getattr(nav.controller, "solve_log", None)  # ipopt_mpc's solves
    if solve_log is not None:
        solve_log.clear()
    result = run_spec(nav, trial_spec, seed, keep_going=True)
    extra = {"entry": trial_entry(name, test), "test": test,
             "start": [float(v) for v in start], "excess_rotation_rad": 0.0}
    if result.record is not None:
        driven = total_rotation(result.record.pose_true[:, 2])
        extra["excess_rotation_rad"] = max(driven - planned, 0.0)
        extra["trace"] = save_trace(out, name, test, result.record)
        extra["step_ms"] = step_percentiles(result.record.solve_ms)
    if solve_log is not None:
        from jaxwheel.control.ipopt_controller import solve_stats

        extra["ipopt"] = solve_stats(solve_log)
    return store.add({**result.summary.to_dict(), **extra}, result.error_text)


def save_trace(out: Path, name: str, test: int, record) -> str:
    """The arrays Figs. 10-12 draw, so a resumed run can draw trials it did not run."""
    rel = Path(name) / "trials" / f"test{test}.npz"
    (out / rel).parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out / rel, **{k: np.asarray(getattr(record, k)) for k in TRACE_ARRAYS})
    return str(rel)


def trial_from_record(record: dict[str, Any]) -> Trial:
    return Trial(int(record["test"]), int(record["seed"]), np.asarray(record["start"], float),
                 record, float(record.get("excess_rotation_rad", 0.0)))


def load_run(out: Path, trial: Trial, label: str) -> dict[str, Any] | None:
    """A trial's trajectory as ``jaxwheel.viz.run_from_record`` gives it (None: it has none,
    e.g. an ``error`` trial)."""
    rel = trial.summary.get("trace")
    if not rel or not (out / rel).is_file():
        return None
    with np.load(out / rel) as z:
        return {"label": label, "t": z["t"], "poses": z["pose_true"],
                "velocities": z["velocity_true"], "commands": z["command"]}


def write_figures(out: Path, results: dict[str, list[Trial]], grid, spec,
                  cfg: DictConfig) -> list[str]:
    """Fig. 10 (panels of case 1), Fig. 11 (trajectories of case 2), Fig. 12 (panels of case 2)."""
    from jaxwheel.viz import compare_panels, compare_trajectories

    written = []
    case1, case2 = int(cfg.figures.case1_test), int(cfg.figures.case2_test)

    def runs(test):
        loaded = [load_run(out, trials[test - 1], f"{name} (test {test})")
                  for name, trials in results.items()]
        return [r for r in loaded if r is not None]

    p10 = out / f"fig10_test{case1}_panels.png"
    compare_panels(runs(case1), title=f"{spec.name}, test {case1}", path=p10)
    p11 = out / f"fig11_test{case2}_trajectories.png"
    start = next(iter(results.values()))[case2 - 1].start
    compare_trajectories(runs(case2), grid=grid, start=start, goal=spec.goals[-1],
                         arrow_spacing_m=float(cfg.figures.arrow_spacing_m),
                         title=f"{spec.name}, test {case2}", path=p11)
    p12 = out / f"fig12_test{case2}_panels.png"
    compare_panels(runs(case2), title=f"{spec.name}, test {case2}", path=p12)
    written += [str(p10), str(p11), str(p12)]
    import matplotlib.pyplot as plt

    plt.close("all")
    return written


def write_results(out: Path, name: str, trials: list[Trial], partial: bool = False,
                  provenance: dict | None = None) -> Path:
    """``<name>/results.json`` like evaluate's, plus the override file aggregate.py groups by."""
    from jaxwheel.io.records import write_json
    from jaxwheel.sim.app import aggregate

    run_dir = out / name
    (run_dir / ".hydra").mkdir(parents=True, exist_ok=True)
    (run_dir / ".hydra" / "overrides.yaml").write_text(f"- controller={name}\n")
    episodes = []
    for t in trials:
        ep = dict(t.summary)
        ep["start"] = [float(v) for v in t.start]
        ep["result"], ep["remark"] = result_and_remark(t.summary)
        ep["excess_rotation_rad"] = t.excess_rotation_rad
        episodes.append(ep)
    path = run_dir / "results.json"
    write_json(path, {"episodes": episodes, "aggregate": aggregate(episodes),
                      "partial": bool(partial), "provenance": provenance or {}})
    return path


def check_settings(cfg: DictConfig) -> tuple[list[str], dict[str, Any]]:
    """The controllers and their overrides, or ConfigError before anything runs."""
    controllers = list(cfg.controllers)
    if not controllers:
        raise ConfigError("controllers: give at least one, e.g. controllers=[slerp_mpc,teb]")
    if int(cfg.trials) < 1:
        raise ConfigError(f"trials: must be >= 1, got {cfg.trials}")
    if len(set(controllers)) != len(controllers):
        raise ConfigError(f"controllers: each at most once, got {controllers}")
    if cfg.figures.enabled:
        for key in ("case1_test", "case2_test"):
            if not 1 <= int(cfg.figures[key]) <= int(cfg.trials):
                raise ConfigError(f"figures.{key}: test {cfg.figures[key]} does not exist "
                                  f"(trials = {cfg.trials})")
    extra = OmegaConf.to_container(cfg.controller_overrides, resolve=True) or {}
    unknown = sorted(set(extra) - set(controllers))
    if unknown:
        raise ConfigError(f"controller_overrides: {unknown} not in controllers {controllers}")
    return controllers, extra


def run(cfg: DictConfig, out_dir: str | None = None) -> dict[str, Any]:
    """The app without Hydra's decorator (tests call it with a composed config).

    Crash-safe like evaluate: each trial is appended to ``episodes.jsonl`` as it finishes;
    ``resume=true`` into the same directory runs only the missing ones. On SIGINT/SIGTERM the
    controllers' results.json are written with ``partial: true`` and Interrupted is raised."""
    from jaxwheel.config import to_object
    from jaxwheel.provenance import config_hash, provenance
    from jaxwheel.sim.app import episode_from_config, load_world
    from jaxwheel.sim.episode_store import EpisodeStore

    if out_dir is None:
        from hydra.core.hydra_config import HydraConfig

        out_dir = HydraConfig.get().runtime.output_dir
    out = Path(out_dir)
    controllers, extra = check_settings(cfg)
    spec = episode_from_config(cfg)
    grid = load_world(spec.map_path)
    robot = to_object(cfg.robot, "robot")
    noise = cfg.initial_pose_noise
    starts = [perturbed_start(spec.start, int(cfg.base_seed) + k, float(noise.xy_std_m),
                              float(noise.theta_std_rad), grid, robot,
                              float(noise.min_clearance_m))
              for k in range(int(cfg.trials))]
    planner = to_object(cfg.planner, "planner")
    planned = [planned_rotation(grid, s, spec.goals[-1], robot, planner) for s in starts]
    hashed = OmegaConf.masked_copy(cfg, [k for k in cfg if k not in RUN_KEYS])
    prov = provenance(hashed)
    store = EpisodeStore.open(out, config_hash(hashed), resume=bool(cfg.resume))
    try:
        results = run_controllers(cfg, controllers, extra, grid, spec, starts, planned, store,
                                  out, prov)
    finally:
        store.close()
    threshold = float(cfg.significant_rotation_rad)
    shown = OmegaConf.to_yaml(OmegaConf.masked_copy(
        cfg, ["controllers", "trials", "base_seed", "initial_pose_noise", "controller_overrides"]))
    doc = format_document(spec.name, results, shown, threshold)
    (out / "tables.md").write_text(doc)
    figures = write_figures(out, results, grid, spec, cfg) if cfg.figures.enabled else []
    print(doc)
    for path in figures:
        print(f"figure: {path}")
    print(f"tables: {out / 'tables.md'}", flush=True)
    return {
        name: {"success": sum(t.summary["outcome"] == "reached" for t in trials),
               "trials": len(trials),
               "outcomes": [t.summary["outcome"] for t in trials]}
        for name, trials in results.items()
    }


def run_controllers(cfg, controllers, extra, grid, spec, starts, planned, store, out,
                    prov) -> dict[str, list[Trial]]:
    """Each controller's trials (named as listed: mpc_no_via runs the slerp_mpc controller);
    on SIGINT/SIGTERM the partial results.json of each, then Interrupted again."""
    from jaxwheel.sim.episode_store import Interrupted, signals_raise_interrupted

    results: dict[str, list[Trial]] = {}
    with signals_raise_interrupted():
        try:
            for name in controllers:
                print(f"{name}: {cfg.trials} trials on {spec.name}", flush=True)
                controller_cfg = controller_config(name, extra.get(name))
                results[name] = run_trials(cfg, name, controller_cfg, grid, spec, starts,
                                           planned, store, out)
                write_results(out, name, results[name], provenance=prov)
        except Interrupted as exc:
            store.reload()  # the file is the record (a signal may land between write and append)
            for name in controllers:
                trials = [trial_from_record(r) for r in store.records
                          if str(r.get("entry", "")).startswith(f"{name}/")]
                if trials:
                    write_results(out, name, sorted(trials, key=lambda t: t.test), True, prov)
            print(f"interrupted ({exc}): {len(store.records)} trials are in {store.path}; "
                  f"continue with hydra.run.dir={out} resume=true", file=sys.stderr,
                  flush=True)
            raise
    return results


@hydra.main(version_base="1.3", config_path="pkg://jaxwheel.configs", config_name="paper_tables")
@run_app
def main(cfg: DictConfig) -> dict:
    from jaxwheel.sim.app import enable_compilation_cache
    from jaxwheel.sim.episode_store import Interrupted

    enable_compilation_cache()  # as navigate and evaluate
    try:
        return run(cfg)
    except Interrupted as exc:
        sys.exit(exc.exit_code)


if __name__ == "__main__":
    main()
