"""From a composed Hydra config to episodes and output files (the library side of the apps).

``experiments/navigate.py`` and ``experiments/evaluate.py`` are thin wrappers around
:func:`build_navigator`, :func:`episode_from_config`, :func:`write_episode_outputs` and
:func:`evaluate_suite`; everything works from Python without Hydra too.
"""

from __future__ import annotations

import difflib
import os
import sys
import traceback
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from jaxwheel.config import CONFIG_DIR, to_object
from jaxwheel.errors import ConfigError, JaxwheelError, interrupt_within
from jaxwheel.io.records import write_json
from jaxwheel.maps.grid import OccupancyGrid
from jaxwheel.sim.comfort import comfort_aggregate, comfort_line
from jaxwheel.sim.config import GoalToleranceConfig, SimConfig
from jaxwheel.sim.episode import Navigator
from jaxwheel.sim.record import (
    OUTCOME_ERROR,
    OUTCOME_REACHED,
    OUTCOMES,
    EpisodeRecord,
    EpisodeSummary,
    error_summary,
)
from jaxwheel.sim.suite import EpisodeSpec, load_suite, parse_goals, parse_pose
from jaxwheel.stats import rate_cell, rate_ci


def enable_compilation_cache(path: str | None = None) -> str | None:
    """Persist XLA compilations across runs (the MPC takes ~10-30 s to compile on a busy CPU).

    Directory: ``path``, else ``$JAXWHEEL_JAX_CACHE``, else ``~/.cache/jaxwheel/jax``; the value
    ``off`` disables it. Every compilation is stored (``$JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS``,
    default 0 s): JAX's own default of 1 s leaves the many sub-second ones to compile again in
    every run, ~1.8 s of a 7.8 s slerp_mpc evaluate run (measured; 26 entries, 0.8 MB).
    """
    import jax

    path = path or os.environ.get("JAXWHEEL_JAX_CACHE", "~/.cache/jaxwheel/jax")
    if path == "off":
        return None
    path = os.path.expanduser(path)
    try:
        os.makedirs(path, exist_ok=True)
        jax.config.update("jax_compilation_cache_dir", path)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", float(
            os.environ.get("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", 0.0)))
    except (OSError, AttributeError):  # read-only home or an old jax: just compile every time
        return None
    return path


def quiet_jax_logging() -> None:
    """Hydra's logging config shows JAX's INFO lines (e.g. 'Unable to initialize backend tpu')."""
    import logging

    logging.getLogger("jax").setLevel(logging.WARNING)


def resolve_config_path(path: str) -> str:
    """A relative path resolves against the working directory first, then ``configs/``."""
    p = Path(os.path.expanduser(str(path)))
    if p.is_absolute():
        return str(p)
    if p.exists():
        return str(p.resolve())
    in_configs = Path(CONFIG_DIR) / p
    if in_configs.exists():
        return str(in_configs.resolve())
    return str(p.resolve())


def load_world(path: str | None) -> OccupancyGrid:
    from jaxwheel.maps.io import load_map

    if path is None or str(path) == "":
        raise ConfigError("map.path: no map given (the simulator needs a true world: map.path=...)")
    return load_map(resolve_config_path(str(path)))


def _select(cfg: DictConfig, key: str, default: Any = None) -> Any:
    if key not in cfg or OmegaConf.is_missing(cfg, key):
        return default
    value = cfg[key]
    return OmegaConf.to_container(value, resolve=True) if OmegaConf.is_config(value) else value


def build_navigator(cfg: DictConfig) -> Navigator:
    """Validate the robot/sim/planner/controller groups and build the loop (compiles lazily)."""
    robot = to_object(cfg.robot, "robot")
    sim = to_object(cfg.sim, "sim")
    planner = to_object(cfg.planner, "planner")
    controller = cfg.controller  # make_controller validates it with the schema of its name
    return Navigator(robot, sim, planner, controller)


def episode_from_config(cfg: DictConfig) -> EpisodeSpec:
    """The episode a navigate config describes (name, map, start, goal sequence)."""
    name = str(_select(cfg, "name", "episode"))
    start = _select(cfg, "start")
    if start is None:
        raise ConfigError("start: missing (give start=[x,y,theta] or a scenario)")
    # The map group is validated here, the only place that reads it (unknown keys, ranges).
    map_path = to_object(cfg.map, "map").path if "map" in cfg else None
    spec = EpisodeSpec(
        name=name,
        map_path=map_path,
        start=parse_pose(start, "start"),
        goals=parse_goals(_select(cfg, "goal"), _select(cfg, "goals"), ""),
    )
    from jaxwheel.sim.objects3d import parse_objects3d

    objects = _select(cfg, "objects3d")
    spec.objects3d = parse_objects3d(objects, f"scenario {name}: ")
    return spec


def tolerance_for(sim: SimConfig, overrides: dict[str, Any]) -> GoalToleranceConfig:
    if not overrides:
        return sim.goal_tolerance
    values = {**asdict(sim.goal_tolerance), **overrides}
    try:
        return GoalToleranceConfig(**values)
    except ConfigError as exc:
        raise ConfigError(f"goal_tolerance.{exc}") from None


@dataclass
class SpecResult:
    """What :func:`run_spec` gives back: the record (None for an ``error`` episode), the
    summary, and for an ``error`` episode the traceback that made it one."""

    record: EpisodeRecord | None
    summary: EpisodeSummary
    error_text: str = ""


def simulate_spec(
    nav: Navigator, spec: EpisodeSpec, seed: int, grid_cache: dict | None = None,
) -> EpisodeRecord:
    """Run one suite episode under the suite's own rules (goal tolerance, time limit); raises."""
    if spec.error:
        raise ConfigError(spec.error)
    if grid_cache is not None and spec.map_path in grid_cache:
        grid = grid_cache[spec.map_path]
    else:
        grid = load_world(spec.map_path)
        if grid_cache is not None:
            grid_cache[spec.map_path] = grid
    return nav.run(
        grid,
        spec.start,
        spec.goals,
        name=spec.name,
        seed=seed,
        map_path=str(spec.map_path or ""),
        goal_tolerance=tolerance_for(nav.sim, spec.goal_tolerance),
        time_limit_s=spec.time_limit_s,
        objects3d=spec.objects3d,
    )


def run_spec(
    nav: Navigator, spec: EpisodeSpec, seed: int, grid_cache: dict | None = None,
    keep_going: bool = False,
) -> SpecResult:
    """Run one suite/config episode; bad input -> an ``error`` summary instead of raising.

    ``keep_going``: any other exception (a bug) also becomes an ``error`` episode whose message
    says "internal error" and where, so one broken episode does not end a long evaluation.
    Either way ``error_text`` holds the traceback.
    """
    try:
        record = simulate_spec(nav, spec, seed, grid_cache)
        return SpecResult(record, record.summary)
    except JaxwheelError as exc:
        message, trace = str(exc), traceback.format_exc()
    except Exception as exc:  # noqa: BLE001 - a bug in one episode must not end a sweep
        interrupt = interrupt_within(exc)
        if interrupt is not None:
            raise interrupt from None
        if not keep_going:
            raise
        where = traceback.extract_tb(exc.__traceback__)[-1]
        message = (f"internal error: {type(exc).__name__}: {exc} "
                   f"({os.path.basename(where.filename)}:{where.lineno})")
        trace = traceback.format_exc()
    text = f"episode {spec.name}, seed {seed}, map {spec.map_path or '-'}\n{message}\n\n{trace}"
    summary = error_summary(spec.name, int(seed), nav.controller_name, message,
                            str(spec.map_path or ""))
    return SpecResult(None, summary, text)


def write_episode_outputs(record: EpisodeRecord, out_dir: str, cfg: DictConfig | None = None) -> list[str]:
    """summary.json, trajectory.csv, figures, optional animation, rosbag2 (MCAP) log."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    summary_path = out / "summary.json"
    from jaxwheel.provenance import provenance  # commit, config hash, machine: see its module

    write_json(summary_path, {**record.summary.to_dict(), "provenance": provenance(cfg)})
    written.append(str(summary_path))
    if _flag(cfg, "log", "csv", True):
        written += _optional("trajectory CSV", _write_csv, record, out)
    if _flag(cfg, "viz", "figures", True):
        written += _optional("figures", _write_figures, record, out)
    if _flag(cfg, "viz", "animate", False):
        written += _optional("animation", _write_animation, record, out)
    if _flag(cfg, "log", "bag", True):
        written += _optional("rosbag", _write_bag, record, out)
    return written


def _flag(cfg: DictConfig | None, group: str, key: str, default: bool) -> bool:
    if cfg is None or group not in cfg or key not in cfg[group]:
        return default
    return bool(cfg[group][key])


def _optional(what: str, fn, record, out) -> list[str]:
    """Writers live in jaxwheel.io / jaxwheel.viz; a missing writer is a note, not a failure."""
    try:
        paths = fn(record, out)
    except ImportError as exc:
        print(f"note: {what} not written ({exc})", file=sys.stderr)
        return []
    if paths is None:
        return []
    if isinstance(paths, str | os.PathLike):
        return [str(paths)]
    return [str(p) for p in paths]


def _write_csv(record, out):
    from jaxwheel.io import write_trajectory_csv

    path = out / "trajectory.csv"
    write_trajectory_csv(path, record)
    return [path]


def _write_figures(record, out):
    from jaxwheel.viz import plot_episode

    return plot_episode(record, record.true_map, out)


def _write_animation(record, out):
    from jaxwheel.viz import animate_episode

    return animate_episode(record, record.true_map, out)


def _write_bag(record, out):
    from jaxwheel.io.rosbag import write_episode_bag

    path = out / "rosbag"
    write_episode_bag(path, record)
    return [path]


def result_line(summary: EpisodeSummary, out_dir: str | None = None) -> str:
    s = summary
    if s.outcome == OUTCOME_ERROR:
        return f"{s.name}: error: {s.message}"
    line = (
        f"{s.name} [{s.controller}, seed {s.seed}]: {s.outcome} after {s.sim_time_s:.1f} s "
        f"({s.realtime_factor:.2g}x real time), path {s.path_length_m:.2f} m, "
        f"min clearance {s.min_clearance_m:.3f} m, goal error {s.goal_position_error_m:.3f} m / "
        f"{s.goal_heading_error_rad:.3f} rad"
    )
    if s.message:
        line += f" ({s.message})"
    if out_dir:
        line += f" -> {out_dir}"
    return line


# ---------------------------------------------------------------------------- evaluate
SUITES_DIR = Path(CONFIG_DIR) / "suites"
# Keys of an evaluate config that say how to run, not what: they leave the config hash (the
# resume key) unchanged, so a resumed run may add seeds, select episodes or show progress.
RUN_KEYS = ("resume", "only", "limit", "progress", "keep_going", "seed", "seeds", "viz", "log",
            "tracking")
Job = tuple[EpisodeSpec, int]  # a suite entry and its seed


def available_suites() -> list[str]:
    return sorted(p.stem for p in SUITES_DIR.glob("*.json"))


def resolve_suite_path(value: Any) -> str:
    """``suite=public`` -> the shipped ``configs/suites/public.json``; a path still works."""
    names = ", ".join(available_suites())
    if value is None or str(value).strip() in ("", "???"):
        raise ConfigError(f"suite: missing; give suite=<name> (one of: {names}) or "
                          "suite=<path to a suite JSON>")
    text = str(value)
    named = SUITES_DIR / f"{text}.json"
    if os.sep not in text and not text.endswith(".json") and named.is_file():
        return str(named)
    path = resolve_config_path(text)
    if not Path(path).is_file():
        near = difflib.get_close_matches(Path(text).stem, available_suites(), n=3)
        hint = f" (did you mean {' or '.join(near)}?)" if near else ""
        raise ConfigError(f"suite: no suite named {text!r} and no file {path}{hint}; "
                          f"shipped suites: {names}")
    return path


def parse_only(value: Any) -> list[str] | None:
    """``only=office_1`` / ``only=[a,b]`` / ``only='a,b'`` -> names; None or empty -> None."""
    if value is None:
        return None
    items = [value] if isinstance(value, str) else list(value)
    names = [n.strip() for item in items for n in str(item).split(",") if n.strip()]
    return names or None


def select_specs(specs: list[EpisodeSpec], only: Any = None,
                 limit: int | None = None) -> list[EpisodeSpec]:
    """The suite entries ``only`` names (in suite order), then the first ``limit``."""
    names = [s.name for s in specs]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ConfigError(f"suite: entry names must be unique (they key results, resume and "
                          f"only=); repeated: {twice}")
    wanted = parse_only(only)
    if wanted is not None:
        unknown = [n for n in wanted if n not in names]
        if unknown:
            raise ConfigError(f"only: no suite entry {_near(unknown, names)}")
        specs = [s for s in specs if s.name in wanted]
    if limit is not None:
        specs = specs[: int(limit)]
    return specs


def _near(unknown: list[str], names: list[str]) -> str:
    parts = []
    for name in unknown:
        near = difflib.get_close_matches(name, names, n=3, cutoff=0.5)
        parts.append(f"{name!r}" + (f" (did you mean {', '.join(near)}?)" if near else ""))
    shown = ", ".join(names[:12]) + (", ..." if len(names) > 12 else "")
    return f"named {'; '.join(parts)}; entries: {shown}"


def suite_jobs(suite: Any, seeds: int, base_seed: int = 0, only: Any = None,
               limit: int | None = None) -> list[Job]:
    """Every selected suite entry x seed, in suite order."""
    specs = select_specs(load_suite(resolve_suite_path(suite)), only, limit)
    return [(spec, int(base_seed) + k) for spec in specs for k in range(int(seeds))]


def run_jobs(nav: Navigator, jobs: list[Job], *, store=None, progress: bool = True,
             job: int | str | None = None,
             write_outputs: Callable[[EpisodeRecord], Any] | None = None) -> list[dict[str, Any]]:
    """Run the jobs ``store`` (an :class:`~jaxwheel.sim.episode_store.EpisodeStore`) does not
    hold yet, recording each as it finishes; returns the summaries of the jobs run here.

    ``write_outputs(record)`` runs before an episode is recorded, so a kill while it writes
    re-runs that episode. Without a store the summaries only live in memory."""
    from jaxwheel.sim.progress import Progress

    done = store.done() if store is not None else set()
    key = store.config_hash if store is not None else ""
    todo = [(spec, seed) for spec, seed in jobs if (spec.name, seed, key) not in done]
    report = Progress(len(jobs), len(jobs) - len(todo), enabled=progress, job=job)
    if len(todo) < len(jobs):
        report.note(f"resuming: {len(jobs) - len(todo)} of {len(jobs)} episodes already in "
                    f"{store.path}")
    cache: dict[str, OccupancyGrid] = {}
    summaries = []
    try:
        for spec, seed in todo:
            result = run_spec(nav, spec, seed, cache, keep_going=True)
            if write_outputs is not None and result.record is not None:
                write_outputs(result.record)
            summary = result.summary.to_dict()
            if store is not None:
                summary = store.add(summary, result.error_text)
            summaries.append(summary)
            report.update(summary)
    finally:
        report.close()
    return summaries


def failure_outputs(run_dir: str | os.PathLike, cfg: DictConfig | None, every: bool = False):
    """``write_outputs`` for :func:`run_jobs`: the figures and summary of every episode that
    did not reach its goal (of every episode with ``every``) in
    ``episodes/<name>_seed<k>/``."""
    from jaxwheel.sim.episode_store import file_stem

    def write(record: EpisodeRecord) -> None:
        s = record.summary
        if every or s.outcome != OUTCOME_REACHED:
            write_episode_outputs(record, str(Path(run_dir) / "episodes" /
                                              file_stem(s.name, s.seed)), cfg)

    return write


def build_results(records: list[dict[str, Any]], jobs: list[Job] | None = None,
                  partial: bool = False, **extra: Any) -> dict[str, Any]:
    """results.json: the episodes in suite order (recorded ones outside ``jobs`` after them,
    in file order), their aggregate, ``partial``, and ``extra`` keys (provenance)."""
    order = {(spec.name, seed): i for i, (spec, seed) in enumerate(jobs or [])}
    episodes = sorted(records, key=lambda r: order.get((r["name"], r["seed"]), len(order)))
    expected = {spec.name: spec.expected_outcome for spec, _ in jobs or []
                if spec.expected_outcome is not None}
    if expected:  # suites that say what a correct run ends with (narrow passages)
        episodes = [with_expected(r, expected.get(r["name"])) for r in episodes]
    return {"episodes": episodes, "aggregate": aggregate(episodes), "partial": bool(partial),
            **extra}


def with_expected(record: dict[str, Any], expected: str | None) -> dict[str, Any]:
    """The summary with ``expected_outcome`` and ``as_expected`` (its outcome is that one; an
    ``error`` episode is neither) when the suite entry gives one."""
    if expected is None:
        return record
    as_expected = None if record["outcome"] == OUTCOME_ERROR else record["outcome"] == expected
    return {**record, "expected_outcome": expected, "as_expected": as_expected}


def evaluate_suite(
    nav: Navigator, suite_path: str, seeds: int, base_seed: int = 0, progress: bool = True,
    limit: int | None = None, only: Any = None,
) -> dict[str, Any]:
    """Run every suite entry x seed in one process (compiled functions shared), in memory.

    The evaluate app runs the same jobs through an episode store (crash-safe, resumable)."""
    jobs = suite_jobs(suite_path, seeds, base_seed, only, limit)
    return build_results(run_jobs(nav, jobs, progress=progress), jobs)


def _outcome(summary: EpisodeSummary | dict[str, Any]) -> str:
    return summary["outcome"] if isinstance(summary, dict) else summary.outcome


def aggregate(summaries: list[EpisodeSummary] | list[dict[str, Any]]) -> dict[str, Any]:
    """Outcome counts; ``success_rate`` over the ``scored`` episodes: an ``error`` episode
    (bad input, a crash) says nothing about the controller and is only counted (None: no
    episode was scored)."""
    counts = {o: 0 for o in OUTCOMES}
    for s in summaries:
        counts[_outcome(s)] = counts.get(_outcome(s), 0) + 1
    n = len(summaries)
    scored = n - counts[OUTCOME_ERROR]
    counts["episodes"] = n
    counts["scored"] = scored
    counts["success_rate"] = counts[OUTCOME_REACHED] / scored if scored else None
    # Wilson 95 % interval (jaxwheel.stats): 18/18 is [0.82, 1.00], not "1.00 +- 0.00".
    iv = rate_ci(counts[OUTCOME_REACHED], scored)
    counts["success_ci95"] = [iv.low, iv.high] if scored else None
    counts["comfort"] = comfort_aggregate([_as_dict(s) for s in summaries])
    judged = [s for s in map(_as_dict, summaries) if s.get("as_expected") is not None]
    if judged:  # the suite says which outcome is right (an infeasible passage: safe_stop)
        counts["as_expected"] = sum(bool(s["as_expected"]) for s in judged)
        counts["expected_scored"] = len(judged)
    return counts


def _as_dict(summary: EpisodeSummary | dict[str, Any]) -> dict[str, Any]:
    return summary if isinstance(summary, dict) else summary.to_dict()


def format_table(summaries: list[EpisodeSummary] | list[dict[str, Any]]) -> str:
    header = f"{'episode':<24} {'seed':>4} {'outcome':<10} {'time_s':>7} {'path_m':>7} " \
             f"{'clear_m':>7} {'pos_err':>7} {'head_err':>8}  message"
    rows = [header, "-" * len(header)]

    def f(v, w, p):
        return f"{v:>{w}.{p}f}" if isinstance(v, float | int) and np.isfinite(v) else f"{'-':>{w}}"

    for s in map(_as_dict, summaries):
        rows.append(
            f"{s['name'][:24]:<24} {s['seed']:>4} {s['outcome']:<10} {f(s['sim_time_s'], 7, 1)} "
            f"{f(s['path_length_m'], 7, 2)} {f(s['min_clearance_m'], 7, 3)} "
            f"{f(s['goal_position_error_m'], 7, 3)} {f(s['goal_heading_error_rad'], 8, 3)}  "
            f"{(s.get('message') or '')[:60]}"
        )
    agg = aggregate(summaries)
    rows += ["-" * len(header), aggregate_line(agg), comfort_line(agg["comfort"])]
    return "\n".join(rows)


def aggregate_line(agg: dict[str, Any]) -> str:
    """``reached 5  safe_stop 0  collision 0  timeout 0  success_rate 1.00 [0.57, 1.00] n=5
    error 2 (not scored)``: the rate with its Wilson 95 % interval and n."""
    scored = [o for o in OUTCOMES if o != OUTCOME_ERROR]
    line = "  ".join(f"{k} {agg[k]}" for k in scored)
    line += f"  success_rate {rate_cell(agg[OUTCOME_REACHED], agg['scored'])}" \
        if agg["scored"] else "  success_rate - (no episode scored)"
    if "as_expected" in agg:
        line += f"  as_expected {rate_cell(agg['as_expected'], agg['expected_scored'])}"
    return line + f"  error {agg[OUTCOME_ERROR]} (not scored)"
