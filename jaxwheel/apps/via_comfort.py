"""The via-point ablation judged on ride comfort (issue 24 item 3): one command, one table, one figure.

    python experiments/via_comfort.py                       # run every setting x suite, then report
    python experiments/via_comfort.py run=false             # report on what out/ already holds
    python experiments/via_comfort.py 'settings={sclerp: [], none: [controller=mpc_no_via]}'

Each setting (``via_comfort.yaml``: the via methods sclerp / decoupled / paper_appendix / none,
the gamma grid, the tau sets) runs each suite (the paper corridor's 8 noisy trials, the public
suite; ``suites_of.<setting>`` narrows a setting to some of them, ``common`` are overrides
every run takes, e.g. the sensing) as one ``jaxwheel-evaluate`` process into
``out/<setting>/<suite>`` with ``resume=true`` (a rerun skips finished episodes; a Ctrl-C loses
at most the running one). Then one block per suite (every setting that ran it) and, with more
than one suite, one over the suites pooled (the settings that ran all of them), each with:

- a table: per setting success (Wilson 95 %), time to goal (reached episodes) and each comfort
  metric (every episode that ran; :mod:`jaxwheel.sim.comfort`), means with seeded BCa
  bootstrap 95 % intervals, n stated;
- paired tests of every setting against ``reference`` on the same episodes (name, seed):
  Wilcoxon signed-rank on each comfort metric and on time to goal (pairs where both reached),
  median difference (this - reference) and the two-sided p (not adjusted for multiplicity);
- a plain sentence per via method: is the reference's ride more directional (less total
  heading change and less rotation beyond the plan) than that method's, and by how much
  (means over the paired episodes);
- a figure: one panel per comfort metric against time to goal, one point per setting, both
  intervals as error bars (``via_comfort_<suite>.png``; the last block ``via_comfort.png``).

``via_comfort.md`` holds the blocks, ``via_comfort.json`` the same numbers.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import hydra
import numpy as np
from omegaconf import DictConfig, OmegaConf

from jaxwheel import stats
from jaxwheel.config import register_configs, run_app
from jaxwheel.errors import ConfigError, exit_on_interrupt

register_configs()

LABELS = {"excess_rotation_rad": "excess rotation [rad]",
          "total_heading_change_rad": "total abs. heading change [rad]",
          "w_saturated_fraction": "w saturated [fraction of time]",
          "w_reversals": "w reversals", "ang_jerk_p95": "angular jerk p95 [rad/s^3]",
          "seat_wd_rms": "seat W_d-weighted RMS [m/s^2]"}


def run_setting(out: Path, setting: str, overrides: list[str], suite: str,
                suite_overrides: list[str]) -> Path:
    """One evaluate process for a setting on a suite (resumable); its run directory."""
    run_dir = out / setting / suite
    cmd = [sys.executable, "-m", "jaxwheel.apps.evaluate", f"suite={suite}",
           *suite_overrides, *overrides, "progress=false", "keep_going=true", "resume=true",
           f"hydra.run.dir={run_dir}"]
    print(f"[{setting} / {suite}] {' '.join(cmd[3:])}", flush=True)
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode not in (0, 1) or not (run_dir / "results.json").is_file():
        raise ConfigError(f"settings.{setting} on {suite}: evaluate exited {proc.returncode}: "
                          f"{proc.stderr.strip().splitlines()[-1:] or proc.stdout[-300:]}")
    return run_dir


def load_episodes(out: Path, setting: str, suites: list[str]) -> list[dict[str, Any]]:
    """The setting's episodes over every suite (names are unique across the shipped suites)."""
    episodes = []
    for suite in suites:
        path = out / setting / suite / "results.json"
        partial = path.with_name("episodes.jsonl")  # a run still going or interrupted
        if path.is_file():
            episodes += json.loads(path.read_text())["episodes"]
        elif partial.is_file():
            episodes += [json.loads(line) for line in partial.read_text().splitlines()
                         if line.strip()]
    return episodes


def metric_values(episodes: list[dict[str, Any]], metric: str) -> list[float]:
    """Per episode that ran: the comfort metric (NaN when null); time: reached episodes only."""
    out = []
    for ep in episodes:
        if ep.get("outcome") == "error":
            continue
        if metric == "time_to_goal_s":
            out.append(float(ep["sim_time_s"]) if ep.get("outcome") == "reached" else np.nan)
        else:
            value = (ep.get("comfort") or {}).get(metric)
            out.append(np.nan if value is None else float(value))
    return out


def summarise(episodes, metrics, cfg) -> dict[str, Any]:
    """Success (Wilson) and every metric's mean with its bootstrap interval."""
    ran = [e for e in episodes if e.get("outcome") != "error"]
    k = sum(e.get("outcome") == "reached" for e in ran)
    row = {"episodes": len(ran), "reached": k, "collisions":
           sum(e.get("outcome") == "collision" for e in ran),
           "success": vars(stats.rate_ci(k, len(ran), float(cfg.confidence)))}
    for m in ["time_to_goal_s", *metrics]:
        row[m] = vars(stats.bootstrap_ci(metric_values(episodes, m), float(cfg.confidence),
                                         int(cfg.bootstrap_seed), int(cfg.bootstrap_resamples)))
    return row


def paired(ref_eps, eps, metrics) -> dict[str, Any]:
    """Wilcoxon signed-rank of this - reference on each metric over the same episodes."""
    pairs = [(a, b) for a, b in stats.pair_by_episode(ref_eps, eps)
             if "error" not in (a.get("outcome"), b.get("outcome"))]
    out = {}
    for m in ["time_to_goal_s", *metrics]:
        a = np.array([metric_values([x], m)[0] for x, _ in pairs])
        b = np.array([metric_values([y], m)[0] for _, y in pairs])
        both = np.isfinite(a) & np.isfinite(b)
        # the means over the pairs themselves (the table's means may cover other episodes)
        out[m] = vars(stats.wilcoxon_paired(list(a), list(b))) | {
            "reference_mean": float(a[both].mean()) if both.any() else None,
            "mean": float(b[both].mean()) if both.any() else None}
    return out


def cell(iv: dict[str, Any], fmt: str = "{:.3g}") -> str:
    return stats.mean_cell(stats.Interval(iv["estimate"], iv["low"], iv["high"], iv["n"]), fmt)


def directional_sentence(ref: str, name: str, rows: dict, tests: dict) -> str:
    """Plainly: does the reference turn less than ``name`` (total heading change, excess), over
    the episodes both ran?"""
    parts = []
    for m in ("total_heading_change_rad", "excess_rotation_rad"):
        if m not in tests:
            continue
        t = tests[m]
        mine, theirs = t["reference_mean"], t["mean"]  # over the same episodes
        if mine is None:
            continue
        sig = "significant" if t["p_value"] < 0.05 else "not significant"
        parts.append(f"{LABELS[m].split(' [')[0]}: {ref} {mine:.2f} vs {name} {theirs:.2f} rad, "
                     f"{ref} turns {abs(mine - theirs):.2f} rad "
                     f"({100 * abs(mine - theirs) / max(theirs, 1e-9):.0f} %) "
                     f"{'less' if mine < theirs else 'more'} (paired median {name} - {ref} "
                     f"{t['median_difference']:+.2f} rad, Wilcoxon p = {t['p_value']:.3g}, "
                     f"n = {t['n']}: {sig})")
    total = tests["total_heading_change_rad"]
    less = (total["reference_mean"] or 0.0) < (total["mean"] or 0.0)
    if total["p_value"] >= 0.05:
        verdict = f"not measurably more directional than {name}'s"
    else:
        verdict = (f"more directional than {name}'s" if less
                   else f"less directional than {name}'s (it turns more)")
    return f"- {ref} vs {name}: {ref}'s ride is {verdict}; " + "; ".join(parts) + "."


def format_report(rows, tests, metrics, ref) -> str:
    head = ["setting", "episodes", "success", "collisions", "time to goal [s]",
            *[LABELS.get(m, m) for m in metrics]]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, r in rows.items():
        lines.append("| " + " | ".join([name, str(r["episodes"]), cell(r["success"], "{:.2f}"),
                                        str(r["collisions"]), cell(r["time_to_goal_s"], "{:.1f}"),
                                        *[cell(r[m]) for m in metrics]]) + " |")
    lines += ["", "Mean [95 % interval] n: success Wilson; the others seeded BCa bootstrap over "
              "episodes (time: reached episodes; comfort: every episode that ran).", "",
              f"Paired against **{ref}** (same episodes: name, seed): median difference "
              "(this - reference) and Wilcoxon signed-rank p (two-sided, not adjusted).", "",
              "| setting | pairs | " + " | ".join(["time to goal [s]", *[LABELS.get(m, m)
                                                    for m in metrics]]) + " |",
              "|" + "---|" * (len(metrics) + 3)]
    for name, t in tests.items():
        cells = [f"{t[m]['median_difference']:+.3g} (p={t[m]['p_value']:.2g})"
                 for m in ["time_to_goal_s", *metrics]]
        lines.append(f"| {name} | {t[metrics[0]]['n']} | " + " | ".join(cells) + " |")
    methods = [n for n in ("none", "decoupled", "paper_appendix") if n in tests]
    if methods and "total_heading_change_rad" in metrics:
        lines += ["", "Is the ride more directional with ScLERP via points?", ""]
        lines += [directional_sentence(ref, n, rows, tests[n]) for n in methods]
    return "\n".join(lines)


def plot(path: Path, rows: dict, metrics: list[str], title: str = "") -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = min(3, len(metrics))
    nrows = -(-len(metrics) // cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(5 * cols, 4 * nrows), squeeze=False)
    for ax, m in zip(axes.flat, metrics, strict=False):
        for name, r in rows.items():
            t, c = r["time_to_goal_s"], r[m]
            xerr = [[t["estimate"] - t["low"]], [t["high"] - t["estimate"]]]
            yerr = [[c["estimate"] - c["low"]], [c["high"] - c["estimate"]]]
            ax.errorbar(t["estimate"], c["estimate"], xerr=np.nan_to_num(xerr),
                        yerr=np.nan_to_num(yerr), fmt="o", capsize=3, label=name)
        ax.set_xlabel("time to goal [s] (mean, 95 % CI)")
        ax.set_ylabel(LABELS.get(m, m))
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(metrics):]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=7)
    fig.suptitle("Via-point ablation: comfort against time to goal (one point per setting)"
                 + (f", {title}" if title else ""))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def setting_suites(cfg, settings: dict, suites: dict) -> dict[str, list[str]]:
    """The suites each setting runs: ``suites_of.<setting>`` (a subset of suites) or all."""
    chosen = OmegaConf.to_container(cfg.suites_of, resolve=True) if cfg.get("suites_of") else {}
    out = {}
    for name in settings:
        picked = list(chosen.get(name) or suites)
        unknown = [su for su in picked if su not in suites]
        if unknown:
            raise ConfigError(f"suites_of.{name}: unknown suites {unknown}; known: {list(suites)}")
        out[name] = picked
    return out


def report_block(title: str, episodes: dict, metrics, ref: str, cfg) -> tuple[str, dict, dict]:
    """One table + paired tests + verdicts over ``episodes`` (setting -> its episodes)."""
    rows = {s: summarise(e, metrics, cfg) for s, e in episodes.items()}
    tests = {s: paired(episodes[ref], e, metrics) for s, e in episodes.items() if s != ref}
    return f"## {title}\n\n" + format_report(rows, tests, metrics, ref), rows, tests


def run(cfg: DictConfig) -> dict[str, Any]:
    out = Path(str(cfg.out))
    settings = OmegaConf.to_container(cfg.settings, resolve=True)
    suites = OmegaConf.to_container(cfg.suites, resolve=True)
    common = list(cfg.get("common") or [])
    metrics = list(cfg.metrics)
    ref = str(cfg.reference)
    if ref not in settings:
        raise ConfigError(f"reference: {ref!r} is not one of settings {list(settings)}")
    unknown = [m for m in metrics if m not in LABELS]
    if unknown:
        raise ConfigError(f"metrics: unknown {unknown}; known: {list(LABELS)}")
    where = setting_suites(cfg, settings, suites)
    if cfg.run:
        # suite by suite: an interrupted run has every setting on the first suites
        jobs = [(s, list(o), su, [*common, *so]) for su, so in suites.items()
                for s, o in settings.items() if su in where[s]]
        with ThreadPoolExecutor(max_workers=max(1, int(cfg.jobs))) as pool:
            list(pool.map(lambda j: run_setting(out, *j), jobs))
    missing = [s for s in settings if not load_episodes(out, s, where[s])]
    if missing:
        raise ConfigError(f"out: no results for settings {missing} under {out} (run=true runs them)")
    # one block per suite (every setting that ran it), then the suites pooled (the settings that
    # ran all of them), when there is more than one
    blocks = {su: {s: load_episodes(out, s, [su]) for s in settings if su in where[s]}
              for su in suites}
    if len(suites) > 1:
        blocks["all suites pooled"] = {s: load_episodes(out, s, list(suites))
                                       for s in settings if len(where[s]) == len(suites)}
    texts, results = [], {}
    out.mkdir(parents=True, exist_ok=True)
    for title, episodes in blocks.items():
        if ref not in episodes or not episodes[ref]:
            continue
        text, rows, tests = report_block(title, episodes, metrics, ref, cfg)
        texts.append(text)
        stem = "via_comfort" if title == list(blocks)[-1] else f"via_comfort_{title}"
        results[title] = {"rows": rows, "paired": tests,
                          "figure": str(plot(out / f"{stem}.png", rows, metrics, title))}
    report = "\n\n".join(texts)
    (out / "via_comfort.md").write_text(report + "\n")
    (out / "via_comfort.json").write_text(json.dumps(
        {"reference": ref, "suites": suites, "common": common, "settings": settings,
         "suites_of": where, "blocks": results}, indent=2, default=float) + "\n")
    print(report)
    print(f"table: {out / 'via_comfort.md'}\nfigures: "
          f"{', '.join(r['figure'] for r in results.values())}", flush=True)
    return results[list(results)[-1]] | {"blocks": results}


@hydra.main(version_base="1.3", config_path="pkg://jaxwheel.configs", config_name="via_comfort")
@run_app
def hydra_main(cfg: DictConfig) -> dict:
    return run(cfg)


def main() -> None:
    """The console script. A Ctrl-C reaches the evaluate process too (it keeps the episodes it
    finished: resume=true): one line and status 130, not a traceback."""
    os.environ.setdefault("JAXWHEEL_THREADS", "1")
    exit_on_interrupt(hydra_main, "every finished episode is kept under out/; run the same "
                                  "command again to resume")


if __name__ == "__main__":
    main()
