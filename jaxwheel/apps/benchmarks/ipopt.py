"""The gradient MPC's step vs native warm-started Ipopt on the same recorded closed-loop problems.

Protocol (:func:`jaxwheel.control.ipopt_crosscheck.crosscheck_scenario`): each seeded random
scenario (jaxwheel.control.problems) is driven ``cycles`` control cycles by ``solve_mpc``; the
problems of cycles 1.. are the benchmark's warm problems: the MPC warm-starts from its MPCState
(``mpc_step_ms``: one ``solve_mpc`` call, median of ``repeats`` after one untimed call), Ipopt
on the CasADi-native NLP (``ipopt.backend``, native by default) from its own previous cycle's
solution and multipliers, shifted one step. Cycle 0 (cold) is reported apart. Tolerances are
matched and stated: the MPC stops once its float32 cost falls by less than
``controller.solver.refine_tol`` (1e-4 relative) between iterations; Ipopt gets ``tol`` of the
same order (``ipopt.tol``, 1e-4 here, 1e-8 in the cross-check), and the cost gap of the two
solutions is reported next to the times. ``ipopt_warm_wall_ms`` is the whole Python call (what a
controller would pay), ``ipopt_warm_solve_ms`` the nlpsol call, of which ``eval_ms`` are CasADi's
function evaluations. Speed-up targets: >= ``target_ratio`` (goal ``goal_ratio``) for the median
native warm wall time over the median MPC step.

    python experiments/benchmarks/ipopt.py                    # defaults: configs/bench/ipopt.yaml
    python experiments/benchmarks/ipopt.py n_problems=5 ipopt.backend=callback
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import jax
import numpy as np
from omegaconf import DictConfig, OmegaConf

from jaxwheel.config import CONFIG_DIR
from jaxwheel.control.config import ControllerConfig
from jaxwheel.control.controller import SlerpMPCController
from jaxwheel.control.ipopt import IpoptSettings
from jaxwheel.control.ipopt_crosscheck import crosscheck_scenario, make_peers, summarize
from jaxwheel.control.problems import (
    ProblemConfig,
    config_section,
    random_scenario,
    scenario_problem,
)
from jaxwheel.robot import WheelchairParams


def _median(rows, *keys) -> float:
    def get(row):
        for k in keys:
            row = row[k]
        return row
    return float(np.median([get(r) for r in rows]))


def run(cfg: DictConfig) -> dict:
    robot = config_section(cfg.get("robot") or {}, WheelchairParams, "ipopt.robot")
    controller_cfg = config_section(cfg.get("controller") or {}, ControllerConfig,
                                    "ipopt.controller")
    problem_cfg = config_section(cfg.get("problems") or {}, ProblemConfig, "ipopt.problems")
    options = config_section(cfg.get("ipopt") or {}, IpoptSettings, "ipopt.ipopt")
    settings = SlerpMPCController(controller_cfg, robot).settings
    peers = make_peers(settings, options, fatrop=False)

    def make_problem(scenario):
        return scenario_problem(SlerpMPCController(controller_cfg, robot), scenario)

    base = jax.random.PRNGKey(int(controller_cfg.solver.seed))
    rows = []
    for i in range(int(cfg.n_problems)):
        scenario = random_scenario(np.random.default_rng([int(cfg.seed), i]), problem_cfg, robot)
        rows += crosscheck_scenario(scenario, make_problem, settings, peers,
                                    jax.random.fold_in(base, i), int(cfg.cycles),
                                    int(cfg.repeats), float(controller_cfg.dt), index=i)
    warm = [r for r in rows if r["kind"] == "warm"]
    summary = summarize(rows, list(peers), float(cfg.pass_ratio))
    step = _median(warm, "jax_ms")
    wall, solve = _median(warm, "ipopt", "wall_ms"), _median(warm, "ipopt", "solve_ms")
    section = {
        "backend": options.backend, "shooting": options.shooting, "tol": options.tol,
        "refine_tol": float(controller_cfg.solver.refine_tol),
        "n_warm_problems": len(warm),
        "mpc_step_ms": {"median": step,
                        "p90": float(np.percentile([r["jax_ms"] for r in warm], 90))},
        "ipopt_warm_wall_ms": {"median": wall},
        "ipopt_warm_solve_ms": {"median": solve},
        "ipopt_warm_eval_ms": {"median": _median(warm, "ipopt", "eval_ms")},
        "ipopt_warm_iterations": {"median": _median(warm, "ipopt", "iterations")},
        "ipopt_warm_over_mpc_step": wall / step,
        "ipopt_warm_solve_over_mpc_step": solve / step,
        "median_rel_gap": _median(warm, "ipopt", "rel_gap"),
        "summary": summary,
    }
    target, goal = float(cfg.target_ratio), float(cfg.goal_ratio)
    ratio = section["ipopt_warm_over_mpc_step"]
    w = summary.get("warm", {}).get("ipopt", {})
    print(f"{len(warm)} warm problems: mpc step (solve_mpc) {step:.2f} ms | native warm Ipopt "
          f"(tol {options.tol:g}; MPC refine_tol {section['refine_tol']:g}, float32) wall "
          f"{wall:.1f} ms, nlpsol {solve:.1f} ms (evaluations "
          f"{section['ipopt_warm_eval_ms']['median']:.1f} ms), "
          f"{section['ipopt_warm_iterations']['median']:.0f} it: x{ratio:.1f} the MPC step "
          f"(target >= x{target:g}: {'met' if ratio >= target else 'MISSED'}; goal x{goal:g}: "
          f"{'met' if ratio >= goal else 'not met'}) | solved {w.get('n_solved', 0)}/"
          f"{len(warm)}, jax <= {cfg.pass_ratio} x ipopt on "
          f"{100 * w.get('pass_rate', float('nan')):.0f} % of those, median gap "
          f"{100 * section['median_rel_gap']:+.3f} %", flush=True)
    return {"ipopt": section}


if __name__ == "__main__":
    defaults = OmegaConf.load(Path(CONFIG_DIR) / "bench" / "ipopt.yaml")
    config = OmegaConf.merge(defaults, OmegaConf.from_cli(sys.argv[1:]))
    print(json.dumps(run(config), indent=2, default=float))
