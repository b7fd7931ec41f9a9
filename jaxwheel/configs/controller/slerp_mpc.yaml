# The paper's SLERP-MPC local controller (default). Every field is documented in
# jaxwheel/control/config.py (ControllerConfig and its sections); values equal the schema defaults.
defaults:
  - base_controller
  - _self_
  - cost: ours              # controller/cost=paper: the paper's terms only (configs/controller/cost/)

name: slerp_mpc
horizon: 30                 # N steps of dt: a 3 s prediction
dt: 0.1                     # s, model discretisation (the control period is separate)
use_accel_limits: true      # |du| <= (a_max, alpha_max) * dt between successive commands
reference:
  nominal_speed: 0.3          # m/s along the path
  goal_decel: 0.15            # m/s^2, reference slows as sqrt(2 a d) near the goal
  heading_blend_distance: 1.0  # m before the goal where headings blend into the goal heading
  turn_at_goal: true          # follow the path's heading, turn to the goal heading in place at the goal
  turn_release_distance: 0.3  # m from the goal that ends the final turn
via:
  method: sclerp              # sclerp | decoupled | paper_appendix | none
  taus: [0.25, 0.5, 0.75]     # via point i enters the cost at step round(tau_i * N)
weights:
  lambda_: 1.0              # paper lambda: tracking J1 + J2
  beta: 0.1                 # paper beta: v^2 effort J3
  gamma: 0.5                # paper gamma: via points J4 + J5
  via_heading: 0.1
  heading: 0.2
  omega: 0.1                # w^2 effort
  rate_v: 20.0              # input-rate smoothness (rider comfort)
  rate_w: 5.0
  terminal: 5.0
  terminal_heading: 2.0     # lets the chair turn in place to the goal heading
  obstacle: 200.0
  state_bounds: 100.0       # eq. 5 local-map window as a penalty
  moving_obstacle: 200.0
cost:
  footprint_model: circles    # circles | rectangle (boundary points: 2.3-4.9x the step time)
  footprint_points: 40        # rectangle only: SDF points on its boundary (7.9 cm apart)
  obstacle_margin: 0.08       # m at full speed (safety.full_speed) ...
  min_obstacle_margin: 0.03   # ... down to this at creep speed (safety.creep_speed)
  moving_obstacle_margin: 0.3
  max_moving_obstacles: 8
  local_window_half_size: 3.0
  state_bounds_margin: 0.3
solver:
  n_samples: 256
  n_refine: 4
  optimizer: lbfgs            # lbfgs | adam
  n_iters: 40
  n_iters_warm: 0             # iterations when warm-started (0: n_iters; a speed knob, see config.py)
  refine_tol: 1.0e-4          # stalled candidates end their refinement early (run time only)
  refine_prune: 1.0           # candidates costing 2x the best do not hold the early stop back
  refine_keep: 2              # warm starts: after refine_keep_after iterations only the refine_keep
  refine_keep_after: 5        # cheapest candidates hold the early stop back (0: off; see config.py)
  learning_rate: 0.15         # adam only
  lbfgs_memory: 10
  lbfgs_form: compact         # compact | two_loop (optax's recursion): the same direction
  lbfgs_step_sizes: [1.0, 0.5, 0.25, 0.1, 0.03]
  refine_tanh_max: 0.6        # refinement starts away from tanh saturation
  sample_std_v: 0.2
  sample_std_w: 0.2
  sample_knots: 4
  seed: 0
safety:
  margin: 0.05                # m: required clearance at full speed ...
  min_margin: 0.03            # ... down to this at |v| + R |w| <= creep_speed, linear between
  creep_speed: 0.1            # m/s
  full_speed: 0.3             # m/s
  footprint_model: rectangle  # rectangle (exact distance to the cells) | circles (the cost's)
  exact_window_cells: 14      # cells searched around the footprint by the exact clearance
  horizon_s: 1.5
  escape_slack: 0.01
  goal_margin_radius: 1.0     # m: near the goal, margins <= the goal pose's own clearance - slack
  goal_margin_slack: 0.01
recovery:
  gamma_scale: 0.1
  hold_cycles: 10
  max_cycles: 30
  stuck_time_s: 8.0
  stuck_progress_m: 0.05
goal:
  tolerance_xy: 0.05          # tighter than the judge (0.10): noisy pose estimate
  tolerance_theta: 0.05
