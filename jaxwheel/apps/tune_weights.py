"""Tune the MPC's cost weights by gradient through batched differentiable closed-loop rollouts.

    python experiments/tune_weights.py
    python experiments/tune_weights.py tuning.iterations=60 tuning.train.n=16 harness.enabled=false
    python experiments/tune_weights.py 'tuning.tune=[lambda_,gamma,rate_v]' tuning.metric_weights.jerk=2

Training and held-out scenarios are seeded random local problems (jaxwheel.control.problems: a
local SDF with obstacles next to a two-arc path, an off-path moving start); each rollout runs the
closed loop of jaxwheel.control.tuning (reference, via points, the MPC unrolled, a lagging drive,
exact unicycle) for ``tuning.rollout.steps`` periods. The objective is a weighted sum of smooth
surrogate metrics (tracking, remaining path, goal heading, collision, jerk), each divided by its
value under the default weights on the training set, so the defaults score
sum(metric_weights) there. Adam on the log weights; the iterate with the lowest training objective
is kept.

Reports the held-out surrogate metrics BEFORE (the controller config's weights) and AFTER, and,
with ``harness.enabled``, the real closed-loop simulator (jaxwheel.sim, the full controller) on a
small held-out suite for both. Writes into the Hydra run directory: tuning.json (history,
metrics, weights) and configs/controller/tuned.yaml, usable as

    python experiments/navigate.py hydra.searchpath=[file://<run dir>/configs] controller=tuned

Measured on the shared 2-core machine (default config: 8 train / 8 held-out scenarios, 30 Adam
steps, ~8 min wall, mostly XLA compilation of the gradient). Seed 0: held-out tuned objective
3.515 -> 3.268 (-7 %: tracking -12 %, goal heading -20 %, jerk -16 %, remaining +0.8 %, the
collision surrogate +69 % of a tiny value); sim harness (first 3 sweep6 episodes) 3/3 -> 3/3
reached, time to goal 16.1 -> 15.7 s; but on paper_corridor (seed 0, same other settings) the
tuned weights took 47.7 s / 9.76 m vs 34.9 s / 8.26 m. Train seed 1 / held-out seed 2000: no
iterate beat the defaults on the training set (the defaults are returned). The gradient norms are
1e5-1e16 or inf (the closed loop is very sensitive to the weights, see jaxwheel.control.tuning),
so the clipped Adam steps act much like a random search and the kept iterate is the best of 31
noisy evaluations. Treat a gain as tentative.
"""

import os
from pathlib import Path

from jaxwheel.config import set_thread_env  # noqa: E402

set_thread_env(int(os.environ.get("JAXWHEEL_THREADS", "1")))  # before jax is imported

import hydra  # noqa: E402
from hydra.core.hydra_config import HydraConfig  # noqa: E402
from omegaconf import DictConfig, OmegaConf  # noqa: E402

from jaxwheel.config import register_configs, run_app  # noqa: E402

register_configs()


def _fmt(x: float) -> str:
    return f"{x:.4g}"


def metrics_table(before: dict, after: dict, names) -> str:
    """Rows 'metric  before  after  change %'."""
    rows = [f"{'metric':<24} {'before':>10} {'after':>10} {'change':>8}"]
    for k in names:
        b, a = before[k], after[k]
        change = 100.0 * (a - b) / abs(b) if b != 0 else float("nan")
        rows.append(f"{k:<24} {_fmt(b):>10} {_fmt(a):>10} {change:>+7.1f}%")
    return "\n".join(rows)


def _finite_or_none(x: float):
    """JSON has no inf/NaN: non-finite numbers are written as null."""
    import math

    return float(x) if math.isfinite(x) else None


def _mean(d: dict) -> dict:
    import numpy as np

    return {k: float(np.mean(np.asarray(v))) for k, v in d.items()}


def evaluate(weights, scenarios, key, settings, mw: dict, scales: dict) -> dict:
    """Surrogate + hard metrics (batch means) and the objective of ``weights``."""
    from jaxwheel.control.tuning import batch_metrics, objective

    smooth, hard = batch_metrics(weights, scenarios, key, settings)
    out = {**_mean(smooth), **_mean(hard)}
    out["objective"] = float(objective(smooth, mw, scales))
    return out


def tune(cfg: DictConfig, verbose: bool = True) -> dict:
    """Training + held-out evaluation (no files, no harness); returns the result dict."""
    import jax
    import jax.numpy as jnp
    import numpy as np
    import optax

    from jaxwheel.config import to_object
    from jaxwheel.control.cost import CostWeights
    from jaxwheel.control.problems import ProblemConfig, config_section, random_scenarios
    from jaxwheel.control.tuning import (
        METRIC_NAMES,
        TuningConfig,
        loss_and_grad,
        make_rollout_settings,
        stack_scenarios,
        weights_from_log,
    )

    robot = to_object(cfg.robot, "robot")
    controller = to_object(cfg.controller, "controller")
    tcfg = config_section(cfg.tuning, TuningConfig, "tuning")
    pcfg = config_section(cfg.problems, ProblemConfig, "problems")
    r = tcfg.rollout
    settings = make_rollout_settings(
        controller, robot, r.steps, r.period, n_samples=r.n_samples, n_refine=r.n_refine,
        n_iters=r.n_iters, substeps=r.substeps, tau_v=r.tau_v, tau_w=r.tau_w,
        collision_margin=r.collision_margin, near_goal_m=r.near_goal_m,
        jerk_length=r.jerk_length, solver=r.solver,
        adam_eps=r.adam_eps, warm_start_gradient=r.warm_start_gradient,
    )
    train = stack_scenarios(random_scenarios(tcfg.train.seed, tcfg.train.n, pcfg, robot),
                            tcfg.n_path_points)
    holdout = stack_scenarios(random_scenarios(tcfg.holdout.seed, tcfg.holdout.n, pcfg, robot),
                              tcfg.n_path_points)
    key = jax.random.PRNGKey(int(cfg.seed))
    base = CostWeights.from_config(controller.weights)
    mw = {k: float(getattr(tcfg.metric_weights, k)) for k in METRIC_NAMES}

    # Metric scales: the defaults' training means (floored).
    ones = {k: 1.0 for k in METRIC_NAMES}
    base_train = evaluate(base, train, key, settings, mw, ones)
    scales = {k: max(base_train[k], float(getattr(tcfg.metric_floors, k))) for k in METRIC_NAMES}

    log0 = {k: jnp.log(getattr(base, k)) for k in tcfg.tune}
    for k, v in log0.items():
        if not np.isfinite(float(v)):
            from jaxwheel.errors import ConfigError

            raise ConfigError(f"tuning.tune: weight {k} is 0 in the controller config; a "
                              "log-parametrised weight must start > 0")
    optimizer = optax.chain(optax.clip_by_global_norm(tcfg.grad_clip),
                            optax.adam(tcfg.learning_rate))
    log_w = dict(log0)
    opt_state = optimizer.init(log_w)
    best = (np.inf, dict(log_w), -1)
    history = []
    for it in range(tcfg.iterations + 1):  # the last pass only evaluates
        value, _, grad = loss_and_grad(log_w, base, train, key, settings, mw, scales)
        value = float(value)
        grad_norm = float(optax.global_norm(grad))
        history.append({"iteration": it, "objective": _finite_or_none(value),
                        "grad_norm": _finite_or_none(grad_norm),
                        "weights": {k: float(jnp.exp(v)) for k, v in log_w.items()}})
        if verbose:
            print(f"iter {it:>3}  train objective {value:.4f}  |grad| {grad_norm:.3g}",
                  flush=True)
        if np.isfinite(value) and value < best[0]:
            best = (value, dict(log_w), it)
        if it == tcfg.iterations:
            break
        grad = jax.tree.map(lambda g: jnp.where(jnp.isfinite(g), g, 0.0), grad)
        updates, opt_state = optimizer.update(grad, opt_state, log_w)
        log_w = optax.apply_updates(log_w, updates)
        log_w = {k: jnp.clip(v, log0[k] - tcfg.max_log_change, log0[k] + tcfg.max_log_change)
                 for k, v in log_w.items()}

    # Iteration 0 is the defaults themselves (exp(log w) may differ from w in the last bit, and
    # the closed loop amplifies that).
    tuned = base if best[2] <= 0 else weights_from_log(best[1], base)
    result = {
        "scales": scales,
        "metric_weights": mw,
        "best_iteration": best[2],
        "history": history,
        "default_weights": {k: float(getattr(base, k)) for k in CostWeights._fields},
        "tuned_weights": {k: float(getattr(tuned, k)) for k in CostWeights._fields},
        "train": {"before": evaluate(base, train, key, settings, mw, scales),
                  "after": evaluate(tuned, train, key, settings, mw, scales)},
        "holdout": {"before": evaluate(base, holdout, key, settings, mw, scales),
                    "after": evaluate(tuned, holdout, key, settings, mw, scales)},
        "n_train": tcfg.train.n,
        "n_holdout": tcfg.holdout.n,
    }
    return result


def harness(cfg: DictConfig, tuned_weights: dict, verbose: bool = True) -> dict:
    """Default vs tuned weights in the real closed-loop simulator on ``harness.suite``."""
    import numpy as np

    from jaxwheel.sim.app import build_navigator, evaluate_suite

    out = {}
    for label, weights in (("before", None), ("after", tuned_weights)):
        c = cfg.copy()
        if weights is not None:
            OmegaConf.update(c, "controller.weights", weights, merge=True)
        nav = build_navigator(c)
        res = evaluate_suite(nav, str(cfg.harness.suite), int(cfg.harness.seeds),
                             base_seed=int(cfg.seed), progress=False, limit=cfg.harness.limit)
        eps = res["episodes"]
        reached = [e for e in eps if e["outcome"] == "reached"]

        def mean(key, rows):
            vals = [float(e[key]) for e in rows if e.get(key) is not None
                    and np.isfinite(float(e[key]))]
            return float(np.mean(vals)) if vals else float("nan")

        out[label] = {
            "episodes": len(eps),
            "success_rate": res["aggregate"]["success_rate"],
            "collisions": res["aggregate"].get("collision", 0),
            "time_to_goal_s": mean("sim_time_s", reached),
            "path_length_m": mean("path_length_m", reached),
            "goal_heading_error_rad": mean("goal_heading_error_rad", reached),
            "min_clearance_m": float(min((e["min_clearance_m"] for e in eps
                                          if e.get("min_clearance_m") is not None),
                                         default=float("nan"))),
            "outcomes": {e["name"]: e["outcome"] for e in eps},
        }
        if verbose:
            print(f"harness {label}: {out[label]}", flush=True)
    return out


def write_tuned_config(run_dir: str, controller_node, tuned_weights: dict) -> Path:
    """``<run_dir>/configs/controller/tuned.yaml``: the controller config with the tuned weights."""
    node = OmegaConf.to_container(controller_node, resolve=True)
    node["weights"] = {k: float(v) for k, v in tuned_weights.items()}
    node["name"] = "slerp_mpc"
    body = {"defaults": ["base_controller", "_self_"], **node}
    path = Path(run_dir) / "configs" / "controller" / "tuned.yaml"
    path.parent.mkdir(parents=True, exist_ok=True)
    header = ("# Weights tuned by experiments/tune_weights.py (tuning.json next to configs/).\n"
              f"# python experiments/navigate.py hydra.searchpath=[file://{path.parents[1]}] "
              "controller=tuned\n")
    path.write_text(header + OmegaConf.to_yaml(OmegaConf.create(body)))
    return path


def navigate_command(run_dir: str) -> str:
    configs = Path(run_dir).resolve() / "configs"
    return f"python experiments/navigate.py hydra.searchpath=[file://{configs}] controller=tuned"


def run(cfg: DictConfig, out_dir: str | None = None, verbose: bool = True) -> dict:
    """The app without Hydra's decorator (tests call it with a composed config)."""
    from jaxwheel.control.tuning import METRIC_NAMES
    from jaxwheel.io.records import write_json

    out_dir = out_dir or HydraConfig.get().runtime.output_dir
    result = tune(cfg, verbose=verbose)
    names = [*METRIC_NAMES, "objective", "min_clearance_m", "final_goal_distance_m",
             "final_heading_error_rad"]
    hold = result["holdout"]
    if verbose:
        print(f"\nheld-out surrogate metrics ({result['n_holdout']} scenarios, "
              f"best iteration {result['best_iteration']}):")
        print(metrics_table(hold["before"], hold["after"], names))
        print("\nweights:")
        for k in result["default_weights"]:
            b, a = result["default_weights"][k], result["tuned_weights"][k]
            if abs(a - b) > 1e-6 * abs(b):
                print(f"  {k:<18} {_fmt(b):>10} -> {_fmt(a):>10}")
    better = (result["best_iteration"] > 0
              and hold["after"]["objective"] < hold["before"]["objective"])
    result["holdout_improved"] = bool(better)
    if verbose:
        verdict = "beat" if better else "did NOT beat"
        print(f"\ntuned weights {verdict} the defaults on the held-out tuned metric "
              f"({hold['before']['objective']:.4f} -> {hold['after']['objective']:.4f})")
    if bool(cfg.harness.enabled):
        result["harness"] = harness(cfg, result["tuned_weights"], verbose=verbose)
    tuned_path = write_tuned_config(out_dir, cfg.controller, result["tuned_weights"])
    result["tuned_config"] = str(tuned_path)
    result["navigate_command"] = navigate_command(out_dir)
    write_json(Path(out_dir) / "tuning.json", result)
    if verbose:
        print(f"\ntuned controller config: {tuned_path}")
        print(result["navigate_command"], flush=True)
    return result


@hydra.main(version_base="1.3", config_path="pkg://jaxwheel.configs", config_name="tune_weights")
@run_app
def main(cfg: DictConfig) -> None:
    from jaxwheel.sim.app import enable_compilation_cache, quiet_jax_logging

    quiet_jax_logging()
    enable_compilation_cache()
    run(cfg)


if __name__ == "__main__":
    main()
