"""Collect a sweep directory into tables and plots with 95% confidence intervals, each stating n.

    python experiments/evaluate.py -m +experiment=gamma_sweep          # writes multirun/evaluate/<t>
    python experiments/aggregate.py dir=multirun/evaluate/<t>          # or dir=latest
    python experiments/aggregate.py dir=... compare=controller:teb     # paired tests against teb

Every directory below ``dir`` that holds a ``results.json`` (written by ``evaluate``) is one run;
its ``.hydra/overrides.yaml`` (written by Hydra) says which configuration it ran. Runs whose
overrides differ only in ignored keys (``seed`` ...) are pooled into one configuration, and the
statistics pool its episodes (every suite entry x seed is one episode; :mod:`jaxwheel.stats`):

- rates (``success``, ``collision``): ``k`` of the ``n`` episodes that ran (``error`` episodes
  are input errors, not outcomes: they are counted apart and left out of ``n``), with the Wilson
  95% interval (18/18 -> 1.00 [0.82, 1.00]);
- continuous metrics: the mean over the episodes where the metric applies, with a seeded BCa
  bootstrap interval that resamples episodes. Episodes, not seeds, are the resampled unit: a
  sweep often has 1-3 seeds (BARN: one), too few clusters for a seed-level interval, and the
  suite's scenarios are the main source of spread. Repeats of one scenario under different
  seeds are correlated, so with many seeds per scenario the interval is somewhat optimistic;
- with ``compare`` (default ``first``: the first configuration of the table), a paired table
  of every other configuration against that reference on the episodes both ran (matched by
  ``(name, seed)``): exact McNemar on success, Wilcoxon signed-rank on time to goal over the
  pairs where both reached. ``compare=key:value[,key:value]`` (or ``key=value``, quoted on the
  command line) picks the reference by its overrides; ``compare=null`` skips the table.

Metrics, per episode:

- ``success``: outcome ``reached`` (1/0); ``collision``: outcome ``collision`` (1/0);
- ``time_to_goal_s``, ``path_length_m``, ``goal_heading_error_rad``: over reached episodes only
  (a failed run has no time to goal, and its path or heading say nothing comparable);
- ``rms_jerk``: RMS jerk of the true forward speed (m/s^3), a ride-comfort measure, over every
  episode that ran; ``solve_ms``: the median controller compute time of each episode;
- ``barn_score`` (BARN suites): the challenge's score (:mod:`jaxwheel.sim.barn`);
- the comfort metrics (:data:`COMFORT_METRICS`, the summary's ``comfort`` entry,
  :mod:`jaxwheel.sim.comfort`): over every episode that ran, in a table of their own
  (``comfort.md``, also printed).

Writes ``aggregate.md`` (Markdown tables), ``aggregate.csv``, ``aggregate.json`` (with the
paired table under ``paired``) and ``aggregate.png`` (one panel per metric, error bars = the
confidence interval) into ``out`` (default ``<dir>/aggregate``).
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
from dataclasses import dataclass, field
from fnmatch import fnmatch
from pathlib import Path
from typing import Any

import numpy as np

from jaxwheel import stats
from jaxwheel.errors import JaxwheelError

# Metric name -> (table heading, format). Order = table and figure order.
METRICS: dict[str, tuple[str, str]] = {
    "success": ("success rate", "{:.2f}"),
    "collision": ("collision rate", "{:.2f}"),
    "time_to_goal_s": ("time to goal [s]", "{:.1f}"),
    "path_length_m": ("path length [m]", "{:.2f}"),
    "goal_heading_error_rad": ("goal heading error [rad]", "{:.3f}"),
    "rms_jerk": ("RMS jerk [m/s^3]", "{:.2f}"),
    "solve_ms": ("solve time [ms]", "{:.1f}"),
    "barn_score": ("BARN score", "{:.3f}"),
}
# The summary's comfort entry (jaxwheel.sim.comfort; a table of their own in aggregate.md).
COMFORT_METRICS: dict[str, tuple[str, str]] = {
    "excess_rotation_rad": ("excess rotation [rad]", "{:.2f}"),
    "total_heading_change_rad": ("total abs. heading change [rad]", "{:.2f}"),
    "w_saturated_fraction": ("w saturated [fraction]", "{:.3f}"),
    "w_reversals": ("w reversals", "{:.1f}"),
    "lin_accel_rms": ("lin. accel RMS [m/s^2]", "{:.3f}"),
    "lin_accel_p95": ("lin. accel p95 [m/s^2]", "{:.3f}"),
    "ang_accel_rms": ("ang. accel RMS [rad/s^2]", "{:.3f}"),
    "ang_accel_p95": ("ang. accel p95 [rad/s^2]", "{:.3f}"),
    "lin_jerk_rms": ("lin. jerk RMS [m/s^3]", "{:.2f}"),
    "lin_jerk_p95": ("lin. jerk p95 [m/s^3]", "{:.2f}"),
    "ang_jerk_rms": ("ang. jerk RMS [rad/s^3]", "{:.2f}"),
    "ang_jerk_p95": ("ang. jerk p95 [rad/s^3]", "{:.2f}"),
    "lat_accel_rms": ("lat. accel v*w RMS [m/s^2]", "{:.4f}"),
    "lat_accel_p95": ("lat. accel v*w p95 [m/s^2]", "{:.4f}"),
    "seat_wd_rms": ("seat W_d RMS [m/s^2]", "{:.4f}"),
}
METRICS.update(COMFORT_METRICS)
RATES = ("success", "collision")  # binomial intervals; the others are bootstrapped
OUTCOME_KEYS = ("reached", "collision", "safe_stop", "timeout", "error")


class AggregateError(JaxwheelError):
    """Bad aggregate input (no runs found, unreadable results)."""


@dataclass
class Run:
    """One Hydra job: its directory, its overrides and its episode summaries."""

    path: Path
    overrides: dict[str, str]
    episodes: list[dict[str, Any]]
    config: dict[str, Any] = field(default_factory=dict)  # .hydra/config.yaml if present


@dataclass
class GroupStats:
    """One configuration: its episodes and, per metric, the estimate, interval and n."""

    key: tuple[tuple[str, str], ...]
    runs: int
    episodes: int
    seeds: list[int]
    outcomes: dict[str, int]
    metrics: dict[str, stats.Interval]
    episode_list: list[dict[str, Any]] = field(default_factory=list, repr=False)

    def label(self, varying: list[str]) -> str:
        items = dict(self.key)
        keys = varying or list(items)  # one configuration: name it by all its overrides
        shown = [f"{k}={items[k]}" for k in keys if k in items]
        return ", ".join(shown) if shown else "(all)"


@dataclass(frozen=True)
class Settings:
    """How intervals are computed (aggregate.yaml: confidence, bootstrap.*)."""

    confidence: float = 0.95
    bootstrap_method: str = "BCa"
    bootstrap_resamples: int = 9999
    bootstrap_seed: int = 0

    def __post_init__(self) -> None:
        if not 0 < self.confidence < 1:
            raise AggregateError(f"confidence: must be in (0, 1), got {self.confidence}")
        if self.bootstrap_method not in stats.BOOTSTRAP_METHODS:
            raise AggregateError(f"bootstrap.method: expected one of {stats.BOOTSTRAP_METHODS}, "
                                 f"got {self.bootstrap_method!r}")
        if self.bootstrap_resamples < 100:
            raise AggregateError(f"bootstrap.resamples: must be >= 100, got "
                                 f"{self.bootstrap_resamples}")


# ----------------------------------------------------------------------------- reading
def _override_pair(text: str) -> tuple[str, str] | None:
    key, sep, value = str(text).partition("=")
    if not sep:
        return None
    return key.lstrip("+~"), value


def read_overrides(run_dir: Path) -> dict[str, str]:
    """``key -> value`` from Hydra's ``.hydra/overrides.yaml`` (``+``/``~`` prefixes dropped)."""
    import yaml

    path = run_dir / ".hydra" / "overrides.yaml"
    if not path.is_file():
        return {}
    items = yaml.safe_load(path.read_text()) or []
    out = {}
    for item in items:
        pair = _override_pair(item)
        if pair is not None:
            out[pair[0]] = pair[1]
    return out


def find_runs(sweep_dir: str | os.PathLike) -> list[Run]:
    """Every run (a directory holding results.json) below ``sweep_dir``, in a stable order."""
    import yaml

    root = Path(sweep_dir)
    if not root.is_dir():
        raise AggregateError(f"dir: {root} is not a directory")
    found = sorted(root.rglob("results.json"), key=lambda p: _natural_key(p.parent, root))
    runs = []
    for path in found:
        if "aggregate" in path.relative_to(root).parts[:-1]:
            continue  # our own output
        try:
            doc = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise AggregateError(f"{path}: not a readable results.json ({exc})") from None
        episodes = doc.get("episodes") if isinstance(doc, dict) else None
        if not isinstance(episodes, list):
            raise AggregateError(f"{path}: expected {{'episodes': [...], ...}}")
        config_path = path.parent / ".hydra" / "config.yaml"
        config = yaml.safe_load(config_path.read_text()) if config_path.is_file() else {}
        runs.append(Run(path.parent, read_overrides(path.parent), episodes, config or {}))
    if not runs:
        raise AggregateError(f"dir: no results.json below {root} (run evaluate -m first)")
    return runs


def _natural_key(path: Path, root: Path) -> list:
    parts = path.relative_to(root).parts
    return [(0, int(p), "") if p.isdigit() else (1, 0, p) for p in parts]


def latest_sweep(base: str | os.PathLike) -> Path:
    """The newest directory directly below ``base`` (``dir=latest``)."""
    base = Path(base)
    dirs = [p for p in base.iterdir() if p.is_dir()] if base.is_dir() else []
    if not dirs:
        raise AggregateError(f"dir=latest: no sweep directories in {base}")
    return max(dirs, key=lambda p: p.stat().st_mtime)


# ----------------------------------------------------------------------------- metrics
def _num(value: Any) -> float:
    if value is None or isinstance(value, bool):
        return float("nan")
    try:
        return float(value)
    except (TypeError, ValueError):
        return float("nan")


def episode_metrics(ep: dict[str, Any]) -> dict[str, float]:
    """The per-episode values of :data:`METRICS` (NaN where a metric does not apply)."""
    outcome = ep.get("outcome")
    ran = outcome != "error"
    reached = outcome == "reached"
    nan = float("nan")
    solve = ep.get("solve_ms") or {}
    return {
        "success": float(reached) if ran else nan,  # error = an input error, not an outcome
        "collision": float(outcome == "collision") if ran else nan,
        "time_to_goal_s": _num(ep.get("sim_time_s")) if reached else nan,
        "path_length_m": _num(ep.get("path_length_m")) if reached else nan,
        "goal_heading_error_rad": _num(ep.get("goal_heading_error_rad")) if reached else nan,
        "rms_jerk": _num(ep.get("rms_jerk")) if ran else nan,
        "solve_ms": _num(solve.get("median")) if ran and isinstance(solve, dict) else nan,
        "barn_score": _num(ep.get("barn_score")),
        # null (too short a ride, an old summary without comfort) -> NaN: left out of n
        **{k: _num((ep.get("comfort") or {}).get(k)) if ran else nan for k in COMFORT_METRICS},
    }


def metric_interval(name: str, values: list[float], settings: Settings) -> stats.Interval:
    """A rate's Wilson interval (k of n) or a continuous metric's bootstrap interval."""
    x = stats.finite(values)
    if name in RATES:
        return stats.rate_ci(int(np.sum(x)), int(x.size), settings.confidence)
    return stats.bootstrap_ci(x, settings.confidence, settings.bootstrap_seed,
                              settings.bootstrap_resamples, settings.bootstrap_method)


def _ignored(key: str, ignore: list[str]) -> bool:
    return any(fnmatch(key, pattern) for pattern in ignore)


def group_runs(runs: list[Run], ignore: list[str], settings: Settings | None = None
               ) -> list[GroupStats]:
    """Pool runs by their non-ignored overrides; each metric's interval over the pooled episodes."""
    settings = settings or Settings()
    groups: dict[tuple, list[Run]] = {}
    for run in runs:
        key = tuple(sorted((k, v) for k, v in run.overrides.items() if not _ignored(k, ignore)))
        groups.setdefault(key, []).append(run)
    out = []
    for key, members in groups.items():
        episodes = [ep for run in members for ep in run.episodes]
        outcomes = {k: 0 for k in OUTCOME_KEYS}
        for ep in episodes:
            outcome = str(ep.get("outcome"))
            outcomes[outcome] = outcomes.get(outcome, 0) + 1
        rows = [episode_metrics(ep) for ep in episodes]
        metrics = {name: metric_interval(name, [r[name] for r in rows], settings)
                   for name in METRICS}
        seeds = sorted({int(ep.get("seed", 0)) for ep in episodes})
        out.append(GroupStats(key, len(members), len(episodes), seeds, outcomes, metrics,
                              episodes))
    return out


def varying_keys(groups: list[GroupStats]) -> list[str]:
    """Override keys whose value differs between configurations (the sweep's axes)."""
    values: dict[str, set] = {}
    for g in groups:
        for k, v in g.key:
            values.setdefault(k, set()).add(v)
    keys = [k for k, vs in values.items() if len(vs) > 1 or any(k not in dict(g.key) for g in groups)]
    return sorted(keys)


def _sort_value(text: str):
    try:
        return (0, float(text), "")
    except ValueError:
        return (1, 0.0, text)


def sort_groups(groups: list[GroupStats], varying: list[str]) -> list[GroupStats]:
    return sorted(groups, key=lambda g: [_sort_value(dict(g.key).get(k, "")) for k in varying])


# ----------------------------------------------------------------------------- BARN
def add_barn_scores(runs: list[Run], mode: str | bool, barn_cfg: Any = None) -> bool:
    """Set ``episode['barn_score']`` for runs of a BARN suite; returns whether any was scored.

    The reference path length per episode comes from the suite file the run used (its
    ``.hydra/config.yaml``: ``suite``): an entry's ``reference_path_m`` if present, else computed
    from its map, start and goal. ``mode``: ``"auto"`` scores suites whose entries all carry
    ``reference_path_m``; ``true`` scores any suite; ``false`` none.
    """
    from jaxwheel.sim.barn import ReferenceLengths, score_episodes
    from jaxwheel.sim.suite import resolve_map_path

    if mode is False or str(mode).lower() == "false":
        return False
    force = mode is True or str(mode).lower() == "true"
    lengths = ReferenceLengths(barn_cfg)
    scored = False
    for run in runs:
        suite = run.config.get("suite") if isinstance(run.config, dict) else None
        if not suite:
            continue
        suite_path = _resolve_suite(str(suite))
        if suite_path is None:
            print(f"note: {run.path}: suite {suite} not found; no BARN score", file=sys.stderr)
            continue
        doc = json.loads(suite_path.read_text())
        entries = doc.get("episodes", []) if isinstance(doc, dict) else doc
        if not force and not all("reference_path_m" in e for e in entries):
            continue
        reference = {}
        for e in entries:
            if "reference_path_m" in e:
                reference[e["name"]] = float(e["reference_path_m"])
            else:
                map_path = resolve_map_path(e["map"], suite_path.parent)
                reference[e["name"]] = lengths(map_path, e["start"], e["goal"])
        for ep, score in zip(run.episodes, score_episodes(run.episodes, reference, lengths.cfg),
                             strict=True):
            ep["barn_score"] = score
        scored = True
    return scored


def _resolve_suite(suite: str) -> Path | None:
    from jaxwheel.config import CONFIG_DIR

    p = Path(os.path.expanduser(suite))
    for candidate in ([p] if p.is_absolute() else [Path.cwd() / p, Path(CONFIG_DIR) / p]):
        if candidate.is_file():
            return candidate.resolve()
    return None


# ----------------------------------------------------------------------------- paired tests
@dataclass(frozen=True)
class Paired:
    """One configuration against the reference on the episodes both ran."""

    label: str
    reference: str
    success: stats.McNemar  # A = reference, B = this configuration
    time_to_goal: stats.Wilcoxon  # differences = this - reference, pairs where both reached

    def as_dict(self) -> dict[str, Any]:
        t = self.time_to_goal
        return {"label": self.label, "reference": self.reference,
                "success": {**vars(self.success)},
                "time_to_goal_s": {**vars(t), "median_difference":
                                   t.median_difference if math.isfinite(t.median_difference)
                                   else None}}


def reference_group(groups: list[GroupStats], compare: Any, varying: list[str]) -> int | None:
    """Index of the reference configuration: ``first``, or the one whose overrides match."""
    if compare is None or str(compare).lower() in ("null", "none", "false", ""):
        return None
    if str(compare).lower() == "first":
        return 0
    # key:value is the same as key=value and needs no quoting on the command line.
    wanted = [_override_pair(item.strip().replace(":", "=", 1) if "=" not in item else item.strip())
              for item in str(compare).split(",")]
    if any(pair is None for pair in wanted):
        raise AggregateError(f"compare: expected first, null or key:value[,key:value], got "
                             f"{compare!r}")
    hits = [i for i, g in enumerate(groups) if all(dict(g.key).get(k) == v for k, v in wanted)]
    if len(hits) != 1:
        labels = [g.label(varying) for g in groups]
        raise AggregateError(f"compare: {compare!r} matches {len(hits)} configurations, need "
                             f"exactly one; configurations: {labels}")
    return hits[0]


def paired_comparisons(groups: list[GroupStats], ref: int, varying: list[str]) -> list[Paired]:
    """Every configuration but ``ref`` against ``ref``, paired by (episode name, seed)."""
    base = groups[ref]
    out = []
    for g in groups:
        if g is base:
            continue
        try:
            pairs = stats.pair_by_episode(base.episode_list, g.episode_list)
        except ValueError as exc:
            raise AggregateError(f"compare: {exc} ({g.label(varying)} or the reference "
                                 f"{base.label(varying)}); compare=null skips the table") from None
        ran = [(a, b) for a, b in pairs if "error" not in (a.get("outcome"), b.get("outcome"))]
        success = stats.mcnemar_exact([a.get("outcome") == "reached" for a, _ in ran],
                                      [b.get("outcome") == "reached" for _, b in ran])
        both = [(a, b) for a, b in ran if a.get("outcome") == b.get("outcome") == "reached"]
        time = stats.wilcoxon_paired([_num(a.get("sim_time_s")) for a, _ in both],
                                     [_num(b.get("sim_time_s")) for _, b in both])
        out.append(Paired(g.label(varying), base.label(varying), success, time))
    return out


def format_paired(rows: list[Paired]) -> str:
    """The paired table (Markdown): outcome counts, McNemar p; time difference, Wilcoxon p."""
    lines = [f"Paired against **{rows[0].reference}** on the same episodes (name, seed):", "",
             "| configuration | pairs n | both reached | only reference | only this | "
             "McNemar p | time pairs n | median Δ time [s] | Wilcoxon p |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        s, t = r.success, r.time_to_goal
        delta = f"{t.median_difference:+.2f}" if math.isfinite(t.median_difference) else "-"
        lines.append(f"| {r.label} | {s.n} | {s.both} | {s.only_a} | {s.only_b} | "
                     f"{s.p_value:.3g} | {t.n} | {delta} | {t.p_value:.3g} |")
    lines += ["", "McNemar: exact two-sided binomial test on the discordant pairs (only "
              "reference / only this reached); error episodes left out. Wilcoxon signed-rank "
              "(two-sided) on this - reference time to goal over the pairs where both reached. "
              "p = 1 when there is nothing to test (no discordant pairs, no pairs); p-values "
              "are not adjusted for multiple comparisons."]
    return "\n".join(lines)


# ----------------------------------------------------------------------------- output
def _cell(iv: stats.Interval, fmt: str) -> str:
    return stats.mean_cell(iv, fmt)


def format_markdown(
    groups: list[GroupStats], varying: list[str], metrics: list[str], settings: Settings
) -> str:
    head = ["configuration", "seeds", "episodes", *[METRICS[m][0] for m in metrics],
            "reached / collision / safe stop / timeout / error"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] * len(head)) + "|"]
    for g in groups:
        outcome_text = " / ".join(str(g.outcomes.get(k, 0)) for k in OUTCOME_KEYS)
        cells = [g.label(varying), str(len(g.seeds)), str(g.episodes),
                 *[_cell(g.metrics[m], METRICS[m][1]) for m in metrics], outcome_text]
        lines.append("| " + " | ".join(cells) + " |")
    pct = f"{100 * settings.confidence:g}%"
    lines.append("")
    lines.append(f"estimate [{pct} confidence interval] n = episodes it is computed over. Rates: "
                 "k/n of the episodes that ran (error episodes excluded), Wilson score interval. "
                 f"Other metrics: mean with a {settings.bootstrap_method} bootstrap interval "
                 f"over episodes ({settings.bootstrap_resamples} resamples, seed "
                 f"{settings.bootstrap_seed}); time, path and heading over reached episodes only; "
                 "no interval from a single value.")
    return "\n".join(lines)


def format_barn(groups: list[GroupStats], varying: list[str], settings: Settings) -> str:
    """The challenge's report (rates over the runs that ran) next to its published DWA row."""
    from jaxwheel.sim.barn import PUBLISHED_DWA

    lines = ["| BARN | runs | success | collision | timeout | other | error | score | "
             "time to goal [s] |", "|---|---|---|---|---|---|---|---|---|"]
    for g in groups:
        n = g.episodes - g.outcomes.get("error", 0)
        counts = [g.outcomes.get(k, 0) for k in ("reached", "collision", "timeout")]
        rates = [stats.rate_cell(k, n, settings.confidence, digits=3) for k in counts]
        other = stats.rate_cell(n - sum(counts), n, settings.confidence, digits=3)
        score, time_s = g.metrics["barn_score"], g.metrics["time_to_goal_s"]
        lines.append(f"| {g.label(varying)} | {g.episodes} | {' | '.join(rates)} | {other} | "
                     f"{g.outcomes.get('error', 0)} | {_cell(score, '{:.4f}')} | "
                     f"{_cell(time_s, '{:.1f}')} |")
    p = PUBLISHED_DWA
    runs = 500
    published = [stats.rate_cell(round(p[k] * runs), runs, settings.confidence, digits=3)
                 for k in ("success", "collision", "timeout")]
    lines.append(f"| published move_base DWA (Gazebo, 50 worlds x 10 runs) | {runs} | "
                 f"{' | '.join(published)} | 0.000 | 0 | {p['score']:.4f} | {p['time_s']:.1f} |")
    lines += ["", "Ours is a kinematic simulator (first-order actuator lag, sensor noise, no wheel "
              "slip or contact dynamics), easier than the challenge's Gazebo: compare with that "
              "caveat. Rates over the runs that ran (errors apart), with Wilson intervals; "
              "'other' = safe stops (the loop's own outcome)."]
    return "\n".join(lines)


def write_csv(path: Path, groups: list[GroupStats], varying: list[str], metrics: list[str]) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        header = [*varying, "seeds", "episodes", *OUTCOME_KEYS]
        for m in metrics:
            header += [m, f"{m}_ci_low", f"{m}_ci_high", f"{m}_n"]
        w.writerow(header)
        for g in groups:
            items = dict(g.key)
            row: list[Any] = [items.get(k, "") for k in varying]
            row += [len(g.seeds), g.episodes, *[g.outcomes.get(k, 0) for k in OUTCOME_KEYS]]
            for m in metrics:
                iv = g.metrics[m]
                row += [iv.estimate, iv.low, iv.high, iv.n]
            w.writerow(row)


def to_json(groups: list[GroupStats], varying: list[str], metrics: list[str]) -> list[dict]:
    return [{
        "overrides": dict(g.key),
        "label": g.label(varying),
        "runs": g.runs,
        "episodes": g.episodes,
        "seeds": g.seeds,
        "outcomes": g.outcomes,
        "metrics": {m: g.metrics[m].as_dict() for m in metrics},
    } for g in groups]


def plot_groups(
    path: Path, groups: list[GroupStats], varying: list[str], metrics: list[str],
    confidence: float = 0.95,
) -> Path:
    """One panel per metric: a line over the swept value (one numeric axis) or bars."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = min(4, len(metrics))
    rows = math.ceil(len(metrics) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.0 * cols, 3.2 * rows), squeeze=False)
    axis_key = varying[0] if len(varying) == 1 else None
    numeric = axis_key is not None and all(
        _sort_value(dict(g.key).get(axis_key, ""))[0] == 0 for g in groups)
    labels = [g.label(varying) for g in groups]
    for ax, m in zip(axes.flat, metrics, strict=False):
        mean = np.array([g.metrics[m].estimate for g in groups])
        lo = np.array([g.metrics[m].low for g in groups])
        hi = np.array([g.metrics[m].high for g in groups])
        err = np.vstack([np.where(np.isfinite(lo), mean - lo, 0.0),
                         np.where(np.isfinite(hi), hi - mean, 0.0)])
        if numeric:
            x = np.array([float(dict(g.key)[axis_key]) for g in groups])
            ax.errorbar(x, mean, yerr=err, marker="o", capsize=4)
            ax.set_xlabel(axis_key)
        else:
            x = np.arange(len(groups))
            ax.bar(x, np.nan_to_num(mean), yerr=err, capsize=4, color="tab:blue", alpha=0.7)
            ax.set_xticks(x, labels, rotation=30, ha="right", fontsize=7)
        ax.set_title(METRICS[m][0], fontsize=10)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(metrics):]:
        ax.set_visible(False)
    fig.suptitle(f"estimate and {100 * confidence:g}% CI over episodes (rates: Wilson; others: "
                 "bootstrap)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def aggregate_dir(
    sweep_dir: str | os.PathLike,
    out_dir: str | os.PathLike | None = None,
    ignore: list[str] | None = None,
    metrics: list[str] | None = None,
    confidence: float = 0.95,
    barn: str | bool = "auto",
    plots: bool = True,
    barn_cfg: Any = None,
    compare: str | None = "first",
    bootstrap: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The whole app as a function: read, group, write tables/CSV/JSON/figure; returns the rows.

    ``bootstrap``: ``{"method", "resamples", "seed"}`` (aggregate.yaml's ``bootstrap``);
    ``compare``: the reference configuration of the paired table (see the module docstring).
    """
    boot = dict(bootstrap or {})
    unknown = sorted(set(boot) - {"method", "resamples", "seed"})
    if unknown:
        raise AggregateError(f"bootstrap: unknown keys {unknown}; known: method, resamples, seed")
    try:
        settings = Settings(float(confidence), str(boot.get("method", "BCa")),
                            int(boot.get("resamples", 9999)), int(boot.get("seed", 0)))
    except (TypeError, ValueError) as exc:
        raise AggregateError(f"confidence/bootstrap: expected numbers ({exc})") from None
    runs = find_runs(sweep_dir)
    ignore = list(ignore if ignore is not None else ["seed"])
    metrics = list(metrics or METRICS)
    unknown = [m for m in metrics if m not in METRICS]
    if unknown:
        raise AggregateError(f"metrics: unknown {unknown}; known: {list(METRICS)}")
    scored = add_barn_scores(runs, barn, barn_cfg)
    if not scored and "barn_score" in metrics:
        metrics.remove("barn_score")
    groups = group_runs(runs, ignore, settings)
    varying = varying_keys(groups)
    groups = sort_groups(groups, varying)
    ref = reference_group(groups, compare, varying) if len(groups) > 1 else None
    paired = paired_comparisons(groups, ref, varying) if ref is not None else []
    out = Path(out_dir) if out_dir else Path(sweep_dir) / "aggregate"
    out.mkdir(parents=True, exist_ok=True)
    comfort = [m for m in metrics if m in COMFORT_METRICS]
    table = format_markdown(groups, varying, [m for m in metrics if m not in comfort], settings)
    if scored:
        table += "\n\n" + format_barn(groups, varying, settings)
    if paired:
        table += "\n\n" + format_paired(paired)
    comfort_table = ("### Ride comfort (jaxwheel.sim.comfort; every episode that ran)\n\n"
                     + format_markdown(groups, varying, comfort, settings)) if comfort else ""
    (out / "aggregate.md").write_text(table + "\n")
    if comfort_table:  # a file of its own: the main table's rows stay one per configuration
        (out / "comfort.md").write_text(comfort_table + "\n")
    write_csv(out / "aggregate.csv", groups, varying, metrics)
    rows = to_json(groups, varying, metrics)
    paired_rows = [p.as_dict() for p in paired]
    (out / "aggregate.json").write_text(json.dumps(
        {"sweep_dir": str(sweep_dir), "confidence": settings.confidence,
         "intervals": {"rates": f"{stats.RATE_METHOD} (scipy.stats.binomtest)",
                       "continuous": {"bootstrap": settings.bootstrap_method,
                                      "resamples": settings.bootstrap_resamples,
                                      "seed": settings.bootstrap_seed,
                                      "unit": "episode"}},
         "varying": varying, "groups": rows, "paired": paired_rows}, indent=2) + "\n")
    written = [out / "aggregate.md", out / "aggregate.csv", out / "aggregate.json"]
    written += [out / "comfort.md"] if comfort_table else []
    if plots:
        written.append(plot_groups(out / "aggregate.png", groups, varying, metrics,
                                   settings.confidence))
    return {"table": table, "comfort_table": comfort_table, "groups": rows,
            "paired": paired_rows, "varying": varying, "files": [str(p) for p in written]}


# ----------------------------------------------------------------------------- app
def run(cfg) -> dict[str, Any]:
    """The app without Hydra's decorator (tests call it with a composed config)."""
    from omegaconf import OmegaConf

    sweep_dir = str(cfg.dir)
    if sweep_dir == "latest":
        sweep_dir = str(latest_sweep(cfg.latest_base))
    barn_cfg = None
    if "barn_score" in cfg and cfg.barn_score is not None:
        from jaxwheel.sim.barn import BarnScoreConfig

        barn_cfg = BarnScoreConfig(**OmegaConf.to_container(cfg.barn_score, resolve=True))
    bootstrap = OmegaConf.to_container(cfg.bootstrap, resolve=True) if "bootstrap" in cfg else None
    result = aggregate_dir(
        sweep_dir, cfg.out, list(cfg.ignore), list(cfg.metrics) if cfg.metrics else None,
        float(cfg.confidence), cfg.barn, bool(cfg.plots), barn_cfg,
        cfg.get("compare", "first"), bootstrap)
    print(result["table"])
    if result["comfort_table"]:
        print("\n" + result["comfort_table"])
    for path in result["files"]:
        print(f"wrote {path}")
    return result


def main() -> None:
    import hydra
    from omegaconf import DictConfig

    from jaxwheel.config import run_app

    @hydra.main(version_base="1.3", config_path="pkg://jaxwheel.configs", config_name="aggregate")
    @run_app
    def app(cfg: DictConfig) -> None:
        run(cfg)

    app()


if __name__ == "__main__":
    main()
