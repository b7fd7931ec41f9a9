# python experiments/aggregate.py dir=multirun/evaluate/<time>     (or dir=latest)
# A sweep directory -> aggregate.md / .csv / .json / .png (see experiments/aggregate.py).
dir: ???                 # a Hydra multirun directory (or any directory holding results.json files)
latest_base: multirun/evaluate  # where dir=latest looks for the newest sweep
out: null                # output directory; null = <dir>/aggregate
confidence: 0.95         # two-sided; rates: Wilson interval of k/n episodes (jaxwheel.stats)
bootstrap:               # the interval of continuous metrics (time, path, jerk, ...) over episodes
  method: BCa            # BCa | percentile | basic (scipy.stats.bootstrap)
  resamples: 9999
  seed: 0                # numpy Generator seed: the same data give the same interval
# Paired table (exact McNemar on success, Wilcoxon on time to goal, pairs by episode name and
# seed) of every configuration against a reference: first (the table's first row) |
# key:value[,key:value] (its overrides, e.g. compare=controller:teb) | null (no paired table).
compare: first
# Override keys (fnmatch patterns) that do not define a configuration: runs differing only in
# these are pooled (their episodes are the samples of the intervals).
ignore: [seed, seeds, progress, limit, threads, resume, keep_going, viz.*, log.*, tracking, hydra.*]
metrics: null            # null = all (comfort: a table of its own): success, collision, time_to_goal_s, path_length_m,
                         # goal_heading_error_rad, rms_jerk, solve_ms, barn_score
barn: auto               # BARN score: auto (suites with reference_path_m) | true | false
barn_score:              # jaxwheel.sim.barn.BarnScoreConfig (the challenge's constants)
  optimal_speed_mps: 2.0
  clip_low: 2.0
  clip_high: 8.0
  clearance_m: 0.165
plots: true

hydra:
  run:
    dir: outputs/aggregate/${jaxwheel.run_id:}
  output_subdir: null
  job:
    chdir: false
