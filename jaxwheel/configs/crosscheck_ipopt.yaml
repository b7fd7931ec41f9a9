# The gradient MPC vs Ipopt (CasADi) on seeded random problems (experiments/crosscheck_ipopt.py).
#   python experiments/crosscheck_ipopt.py n_problems=50 seed=0
#   python experiments/crosscheck_ipopt.py n_problems=20 cycles=4 ipopt.backend=callback
# Schemas: problems -> jaxwheel.control.problems.ProblemConfig, ipopt -> jaxwheel.control.ipopt.IpoptSettings.
defaults:
  - robot: whill_c2
  - controller: slerp_mpc
  - _self_

n_problems: 50       # scenarios
cycles: 4            # closed-loop cycles per scenario: cycle 0 cold, the rest warm problems
seed: 0              # scenario i is drawn from numpy default_rng([seed, i])
repeats: 3           # timed calls per solver and problem (median; JAX after one untimed call)
pass_ratio: 1.01     # a solved problem passes when jax_cost <= pass_ratio * ipopt_cost
fatrop: false        # also run fatrop (CasADi's OCP solver) on the native NLP in its stage-wise layout (docs/ipopt.md)
threads: 1           # XLA/BLAS threads (the machine is shared)

problems:
  map_size_m: 8.0
  resolution: 0.05
  path_length_min: 1.0
  path_length_max: 6.0
  curvature_max: 0.6
  n_obstacles_min: 1
  n_obstacles_max: 4
  obstacle_s_min: 0.4
  obstacle_s_max: 2.0
  obstacle_gap_min: 0.1
  obstacle_gap_max: 0.7
  obstacle_size_min: 0.1
  obstacle_size_max: 0.4
  box_fraction: 0.5
  start_lateral_std: 0.15
  start_heading_std: 0.3
  start_speed_max: 0.35
  start_turn_max: 0.15
  goal_heading_spread: 1.57
  min_start_clearance: 0.1
  max_tries: 100

ipopt:
  backend: native              # native (CasADi expressions) | callback (the JAX cost via callbacks)
  shooting: multiple           # native: multiple | single | stagewise (fatrop's layout; docs/ipopt.md)
  solver: ipopt
  max_grid_cells: 1000000      # native: largest SDF grid accepted
  max_wall_time: 0.0           # per solve (s), 0 = no limit
  hessian: exact               # exact (CasADi / jax.hessian) | limited-memory
  tol: 1.0e-8
  acceptable_tol: 0.1
  acceptable_obj_change_tol: 1.0e-9
  acceptable_iter: 5
  max_iter: 300
  float64: true
  print_level: 0
  linear_solver: mumps
  warm_mu_init: 1.0e-4
  warm_bound_push: 1.0e-6

hydra:
  run:
    dir: outputs/crosscheck_ipopt/${jaxwheel.run_id:}
  job:
    chdir: false
