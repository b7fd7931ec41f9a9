"""What each of our cost terms adds to the paper's cost (issue 21 item 5), in the closed loop.

    python experiments/cost_ablation.py [controller=slerp_mpc] [suite=paper_corridor] [seeds=2]
        [terms=[obstacle,heading]] [any Hydra override of the evaluate config]

Runs the suite with ``controller/cost=ours`` (every term), ``controller/cost=paper`` (the paper's
eq. 4-5 terms only) and ``paper + <term>`` for each of our extra terms (``controller.cost.terms.
<term>=true``; ``accel_limits``: ``controller.use_accel_limits=true``), each variant's loop
built once in this process, and prints one markdown row per variant: outcomes, mean time to
goal, smallest clearance, step time. ``terms=[...]`` restricts the ``paper + <term>`` rows.
"""

from __future__ import annotations

import os
import sys

from jaxwheel.config import set_thread_env

set_thread_env(int(os.environ.get("JAXWHEEL_THREADS", "1")))  # before jax is imported

import numpy as np  # noqa: E402

from jaxwheel.errors import ConfigError  # noqa: E402

OWN_KEYS = ("controller", "suite", "seeds", "terms")


def parse(argv: list[str]) -> tuple[dict[str, str], list[str]]:
    """This script's keys (controller, suite, seeds, terms) and the other Hydra overrides."""
    own, rest = {"controller": "slerp_mpc", "suite": "paper_corridor", "seeds": "2",
                 "terms": ""}, []
    for arg in argv:
        key, sep, value = arg.partition("=")
        if sep and key in OWN_KEYS:
            own[key] = value
        else:
            rest.append(arg)
    return own, rest


def variants(terms: list[str]) -> list[tuple[str, list[str]]]:
    """(label, overrides) of every variant: ours, paper, paper + each term."""
    rows = [("ours", []), ("paper", ["controller/cost=paper"])]
    for term in terms:
        switch = ("controller.use_accel_limits=true" if term == "accel_limits"
                  else f"controller.cost.terms.{term}=true")
        rows.append((f"paper + {term}", ["controller/cost=paper", switch]))
    return rows


def row(label: str, summaries: list[dict]) -> str:
    outcomes = [s["outcome"] for s in summaries]
    reached = [s for s in summaries if s["outcome"] == "reached"]
    time = f"{np.mean([s['sim_time_s'] for s in reached]):.1f}" if reached else "-"
    clear = min((s["min_clearance_m"] for s in summaries
                 if np.isfinite(s.get("min_clearance_m", np.nan))), default=np.nan)
    step = [s["solve_ms"]["median"] for s in summaries if np.isfinite(s["solve_ms"]["median"])]
    return (f"| {label} | {len(reached)}/{len(summaries)} | {outcomes.count('collision')} | "
            f"{outcomes.count('safe_stop')} | {outcomes.count('timeout')} | "
            f"{outcomes.count('error')} | {time} | {clear:.3f} | "
            f"{np.median(step) if step else float('nan'):.1f} |")


def main(argv: list[str]) -> None:
    from hydra import compose, initialize_config_dir

    from jaxwheel.config import CONFIG_DIR, register_configs
    from jaxwheel.control.cost import EXTRA_TERMS
    from jaxwheel.sim.app import build_navigator, run_jobs, suite_jobs

    register_configs()
    own, rest = parse(argv)
    known = (*EXTRA_TERMS, "accel_limits")
    terms = [t for t in own["terms"].strip("[]").split(",") if t] or list(known)
    unknown = sorted(set(terms) - set(known))
    if unknown:
        raise ConfigError(f"terms: unknown {unknown}, expected some of {list(known)}")
    jobs = suite_jobs(own["suite"], int(own["seeds"]))
    print(f"controller={own['controller']} suite={own['suite']} seeds={own['seeds']} "
          f"{' '.join(rest)}\n")
    print("| cost | reached | collision | safe_stop | timeout | error | mean time to goal [s] "
          "| min clearance [m] | step ms (median of episode medians) |")
    print("|---|---|---|---|---|---|---|---|---|", flush=True)
    for label, overrides in variants(terms):
        with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
            cfg = compose(config_name="evaluate",
                          overrides=[f"controller={own['controller']}", *overrides, *rest])
        summaries = run_jobs(build_navigator(cfg), jobs, progress=False)
        print(row(label, summaries), flush=True)


if __name__ == "__main__":
    try:
        main(sys.argv[1:])
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
