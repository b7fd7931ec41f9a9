# python experiments/via_comfort.py [run=false] [settings=...] [suites=...]
# The via-point ablation judged on ride comfort (jaxwheel.apps.via_comfort): every setting runs
# every suite through the evaluate app (one process per setting and suite, resumable), then one
# table (success, time to goal, comfort; 95 % intervals), paired tests of every setting against
# the reference on the same episodes, and a figure: comfort against time to goal.
run: true                # false: only read what out already holds (table + figure again)
out: outputs/via_comfort # one directory per setting and suite below it (resume=true on a rerun)
reference: sclerp        # the setting every other is paired against
# setting name -> evaluate overrides. The via methods, the gamma grid and the tau sets of the
# existing sweeps (experiment/via_ablation, gamma_sweep, tau_sweep); sclerp is the default MPC.
settings:                # names: letters, digits, _ (a ~settings.<name> override removes one)
  sclerp: []
  decoupled: [controller=mpc_decoupled]
  paper_appendix: [controller=mpc_paper_appendix]
  none: [controller=mpc_no_via]
  gamma_0: [controller.weights.gamma=0]
  gamma_1: [controller.weights.gamma=1]
  gamma_2: [controller.weights.gamma=2]
  gamma_5: [controller.weights.gamma=5]
  taus_mid: ["controller.via.taus=[0.5]"]
  taus_four: ["controller.via.taus=[0.2,0.4,0.6,0.8]"]
# suite name -> evaluate overrides (the paper corridor with its 8 noisy trials, the public suite)
suites:
  paper_corridor: [seeds=8, sim.start_noise_xy=0.05, sim.start_noise_theta=0.05]
  public: [seeds=1]
# overrides of every run, e.g. the cheaper sensing [sim.lidar.model=planar, sim.localization=true]
common: []
# setting name -> the suites it runs (a subset of suites; not listed: every suite). The gamma
# grid and the tau sets run the paper corridor only (keeps the run feasible on 2 cores).
suites_of:
  gamma_0: [paper_corridor]
  gamma_1: [paper_corridor]
  gamma_2: [paper_corridor]
  gamma_5: [paper_corridor]
  taus_mid: [paper_corridor]
  taus_four: [paper_corridor]
# comfort metrics in the table, the paired tests and the figure's panels
metrics: [excess_rotation_rad, total_heading_change_rad, w_saturated_fraction, w_reversals,
          ang_jerk_p95, seat_wd_rms]
confidence: 0.95
bootstrap_resamples: 9999
bootstrap_seed: 0
jobs: 1                  # settings run at once (each is one evaluate process; 2 cores: 1-2)

hydra:
  run:
    dir: ${out}
  output_subdir: null
  job:
    chdir: false
