"""Cross-check: the gradient MPC (solve_mpc) vs Ipopt (CasADi) on seeded random problems.

    python experiments/crosscheck_ipopt.py n_problems=50 seed=0
    python experiments/crosscheck_ipopt.py n_problems=20 controller.solver.n_iters=100

    python experiments/crosscheck_ipopt.py ipopt.backend=callback   # the JAX-callback NLP

Each scenario (jaxwheel.control.problems: local map with obstacles near the reference, varied
start states and via points) is driven ``cycles`` closed-loop cycles by solve_mpc; cycle 0 is a
cold problem, the later ones warm problems (each solver warm-started by its own previous cycle).
Ipopt solves the identical NLP (ipopt.backend: native = jaxwheel.control.ipopt_native, the
default; callback = jaxwheel.control.ipopt), fatrop too (fatrop=true, where CasADi has it), and
Ipopt once more from the MPC's solution (a local-optimality check); see
jaxwheel.control.ipopt_crosscheck. Prints a table and writes crosscheck.json into the Hydra run
directory:
{"problems": [{scenario, cycle, kind, jax_cost, jax_ms, ipopt: {status, iterations, cost,
   rel_gap, solve_ms, eval_ms, ipopt_ms, wall_ms}, fatrop: {...}, from_jax: {...}}],
 "summary": {cold: {ipopt: {n_solved, pass_rate, ...}, fatrop, from_jax}, warm: {...}, ...},
 "provenance": {git_commit, git_dirty, version, config_hash, jax, cpu, date, ...}}.
CasADi is the ``ipopt`` extra: without it the app stops with one line naming
``pip install 'jaxwheel[ipopt]'``.
"""

import os
from pathlib import Path

from jaxwheel.config import set_thread_env  # noqa: E402

set_thread_env(int(os.environ.get("JAXWHEEL_THREADS", "1")))  # before jax is imported

import hydra  # noqa: E402
from hydra.core.hydra_config import HydraConfig  # noqa: E402
from omegaconf import DictConfig  # noqa: E402

from jaxwheel.config import register_configs, run_app  # noqa: E402

register_configs()

HEADER = (f"{'#':>3} {'cyc':>3} {'kind':<4} {'jax_cost':>10} {'ipopt':>10} {'gap %':>7} "
          f"{'jax ms':>7} {'in ipopt':>8} {'wall ms':>8} {'it':>4} {'ipopt status':<28} "
          f"{'from jax %':>10} {'fatrop':>22}")


def table_line(row: dict) -> str:
    ip, fj = row["ipopt"], row["from_jax"]
    fatrop = row.get("fatrop")
    fatrop_text = (f"{fatrop['status'][:14]} {100 * fatrop['rel_gap']:+6.2f}" if fatrop else "-")
    return (f"{row['scenario']:>3} {row['cycle']:>3} {row['kind']:<4} {row['jax_cost']:>10.4f} "
            f"{ip['cost']:>10.4f} {100 * ip['rel_gap']:>+7.2f} {row['jax_ms']:>7.2f} "
            f"{ip['ipopt_ms']:>8.1f} {ip['wall_ms']:>8.1f} {ip['iterations']:>4d} "
            f"{ip['status']:<28} {100 * fj['rel_gap']:>+10.3f} {fatrop_text:>22}")


def summary_lines(s: dict, peers) -> list[str]:
    lines = []
    for kind in ("cold", "warm"):
        if kind not in s:
            continue
        for name in peers:
            p = s[kind][name]
            rate = (f"{100 * p['pass_rate']:.0f} % of the {p['n_solved']} it solved"
                    if p["n_solved"] else "no problem solved")
            lines.append(
                f"{kind} {name}: solved {p['n_solved']}/{p['n_problems']} {p['statuses']}; jax <= "
                f"{s['pass_ratio']:g} x {name} on {rate}; median {p['median_iterations']:.0f} it, "
                f"in solver {p['median_ipopt_ms']:.1f} ms + evaluations {p['median_eval_ms']:.1f} "
                f"ms, wall {p['median_wall_ms']:.1f} ms (x{p['wall_over_jax_step']:.1f} the jax "
                f"step {s[kind]['median_jax_ms']:.2f} ms)")
        fj = s[kind]["from_jax"]
        if fj["n_solved"]:
            lines.append(
                f"{kind} ipopt from the jax solution: {fj['n_solved']}/{fj['n_problems']} solved, "
                f"jax within {100 * (s['pass_ratio'] - 1):g} % of that local optimum on "
                f"{100 * fj['locally_optimal_rate']:.0f} %, median improvement "
                f"{100 * fj['median_improvement']:+.3f} %, max {100 * fj['max_improvement']:+.2f} %")
    lines.append(f"max jax bound violation {s['max_jax_violation']:.1e}")
    return lines


def run_crosscheck(cfg: DictConfig, verbose: bool = True) -> dict:
    """The whole cross-check from a composed config; returns the crosscheck.json dict."""
    import jax
    import numpy as np

    from jaxwheel.config import to_object
    from jaxwheel.control.controller import SlerpMPCController
    from jaxwheel.control.ipopt import IpoptSettings
    from jaxwheel.control.ipopt_crosscheck import crosscheck_scenario, make_peers, summarize
    from jaxwheel.control.problems import (
        ProblemConfig,
        config_section,
        random_scenario,
        scenario_problem,
    )
    from jaxwheel.errors import require

    for name in ("n_problems", "repeats", "cycles"):
        require(int(cfg[name]) >= 1, name, f"must be >= 1, got {cfg[name]}")
    robot = to_object(cfg.robot, "robot")
    controller_cfg = to_object(cfg.controller, "controller")
    problem_cfg = config_section(cfg.problems, ProblemConfig, "problems")
    options = config_section(cfg.ipopt, IpoptSettings, "ipopt")
    settings = SlerpMPCController(controller_cfg, robot).settings
    peers = make_peers(settings, options, bool(cfg.fatrop))

    def make_problem(scenario):
        return scenario_problem(SlerpMPCController(controller_cfg, robot), scenario)

    base_key = jax.random.PRNGKey(int(controller_cfg.solver.seed))
    rows = []
    if verbose:
        print(f"ipopt backend {options.backend}, shooting {options.shooting}, peers "
              f"{list(peers)}", flush=True)
        print(HEADER, flush=True)
    for i in range(int(cfg.n_problems)):
        scenario = random_scenario(np.random.default_rng([int(cfg.seed), i]), problem_cfg, robot)
        new = crosscheck_scenario(scenario, make_problem, settings, peers,
                                  jax.random.fold_in(base_key, i), int(cfg.cycles),
                                  int(cfg.repeats), float(controller_cfg.dt), index=i)
        rows += new
        if verbose:
            for row in new:
                print(table_line(row), flush=True)
    summary = summarize(rows, list(peers), float(cfg.pass_ratio))
    summary.update(backend=options.backend, shooting=options.shooting, tol=options.tol,
                   peers=list(peers))
    if verbose:
        for line in summary_lines(summary, peers):
            print(line, flush=True)
    return {"problems": rows, "summary": summary}


@hydra.main(version_base="1.3", config_path="pkg://jaxwheel.configs", config_name="crosscheck_ipopt")
@run_app
def main(cfg: DictConfig) -> dict:
    import json

    from jaxwheel.provenance import provenance
    from jaxwheel.sim.app import enable_compilation_cache

    enable_compilation_cache()  # as navigate and evaluate: 33 -> 8.4 s CPU for n_problems=1
    out = {**run_crosscheck(cfg), "provenance": provenance(cfg)}
    path = Path(HydraConfig.get().runtime.output_dir) / "crosscheck.json"
    path.write_text(json.dumps(out, indent=2))
    print(f"wrote {path}", flush=True)
    return out["summary"]


if __name__ == "__main__":
    main()
