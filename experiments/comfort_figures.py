"""Before/after comfort figures from recorded episodes (issue 24, docs/comfort.md).

    python experiments/comfort_figures.py --map paper_corridor --out docs/figures/comfort_s6 \\
        before=/tmp/run_a/episodes/paper_corridor_seed0 after=/tmp/run_b/episodes/paper_corridor_seed0

Each ``label=dir`` is an episode directory holding the ``trajectory.csv`` that evaluate writes
(``viz.all=true``) or navigate writes. Writes ``<out>_panels.png`` (heading, x, y, v, w of every
run overlaid, the robot's v/w limits dotted) and ``<out>_trajectory.png`` (the executed paths on
the map with heading arrows), and prints each run's w-saturated fraction and w reversals with
the same definitions as the comfort metrics (jaxwheel.sim.comfort, sim.comfort defaults).
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from jaxwheel.config import CONFIG_DIR
from jaxwheel.robot.params import WheelchairParams
from jaxwheel.sim.app import load_world
from jaxwheel.sim.comfort import ComfortConfig, reversals, saturated_fraction
from jaxwheel.viz.compare import compare_panels, compare_trajectories


def read_run(label: str, directory: str) -> dict:
    path = Path(directory) / "trajectory.csv"
    if not path.is_file():
        raise SystemExit(f"error: {label}={directory}: no trajectory.csv there")
    with path.open() as f:
        rows = list(csv.DictReader(f))
    col = lambda k: np.array([float(r[k]) for r in rows])  # noqa: E731
    return {"label": label, "t": col("t"), "poses": np.column_stack([col("x"), col("y"),
                                                                     col("theta")]),
            "velocities": np.column_stack([col("v"), col("w")])}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="label=episode_dir")
    ap.add_argument("--map", default="paper_corridor", help="a world of configs/worlds/")
    ap.add_argument("--out", required=True, help="output path prefix")
    args = ap.parse_args()
    runs = [read_run(*spec.split("=", 1)) for spec in args.runs]
    robot, comfort = WheelchairParams(), ComfortConfig()
    for r in runs:
        w = r["velocities"][:, 1]
        sat = saturated_fraction(w, robot.w_min, robot.w_max, comfort.saturation_fraction)
        print(f"{r['label']}: {r['t'][-1]:.1f} s, w saturated {sat:.3f}, "
              f"w reversals {reversals(w, comfort.reversal_band)}")
    grid = load_world(str(Path(CONFIG_DIR) / "worlds" / f"{args.map}.yaml"))
    limits = (robot.v_min, robot.v_max, robot.w_min, robot.w_max)
    compare_panels(runs, title="before / after", limits=limits, path=f"{args.out}_panels.png")
    compare_trajectories(runs, grid=grid, start=runs[0]["poses"][0], goal=runs[0]["poses"][-1],
                         title=f"{args.map}: before / after", path=f"{args.out}_trajectory.png")
    print(f"figures: {args.out}_panels.png {args.out}_trajectory.png")


if __name__ == "__main__":
    main()
