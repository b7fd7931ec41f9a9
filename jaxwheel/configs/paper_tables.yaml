# python experiments/paper_tables.py [controllers=[slerp_mpc,teb,dwa]] [trials=8]
# The paper's section 4.2 experiment (Tables 1-2, Figs. 10-12) on the paper_corridor scenario.
defaults:
  - config
  - _self_

# configs/controller/<name>.yaml, each built and compiled once; ipopt_mpc: Ipopt every cycle
# with our cost, ipopt_mpc_paper: with the paper's eq. (4)-(5) cost only (controller/cost=paper)
controllers: [slerp_mpc, ipopt_mpc, ipopt_mpc_paper, teb]
trials: 8                       # the paper ran 8 tests per controller
base_seed: 0                    # test k uses seed base_seed + k - 1 (same for every controller)
# Per-controller values merged over its configs/controller/<name>.yaml, e.g.
# {slerp_mpc: {horizon: 20, weights: {gamma: 1.0}}}; command line:
# +controller_overrides.slerp_mpc.horizon=20 (controller.* overrides do not apply here).
controller_overrides: {}
# The seed perturbs the scenario's start: the paper's Gazebo runs started from a re-placed chair.
initial_pose_noise:
  xy_std_m: 0.10
  theta_std_rad: 0.10
  min_clearance_m: 0.10         # redraw a start whose footprint is closer than this to a wall
# A success gets the paper's "*" remark (rotates significantly) when the chair's total turning
# (sum of |heading change|) exceeds that of the A* plan on the known map (with the initial
# alignment) by more than this.
significant_rotation_rad: 1.57
progress: true                  # one line per trial
resume: false                   # true: continue the run in hydra.run.dir=<dir>, skipping its finished trials
figures:
  enabled: true
  case1_test: 1                 # Fig. 10: the panels of this test (paper: Test 1)
  case2_test: 4                 # Figs. 11-12: trajectories and panels of this test (paper: Test 4)
  arrow_spacing_m: 0.8          # heading arrows along the trajectories

hydra:
  run:
    dir: outputs/paper_tables/${jaxwheel.run_id:}
  job:
    chdir: false
  callbacks:
    run_dir_guard:  # refuses a directory holding another run's results (unless resume=true)
      _target_: jaxwheel.run_dir.RunDirGuard
