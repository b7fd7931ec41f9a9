# The MPC step vs native warm-started Ipopt on recorded closed-loop problems (experiments/benchmarks/ipopt.py).
# Each scenario (jaxwheel.control.problems) is driven `cycles` cycles by the MPC; cycles 1.. are the
# warm problems timed (both solvers warm-started by their own previous cycle), cycle 0 is cold.
n_problems: 10       # scenarios
cycles: 4            # closed-loop cycles per scenario (cycle 0 cold, 1.. warm)
seed: 100            # scenario i is drawn from numpy default_rng([seed, i])
repeats: 3           # timed calls per solver and problem (median; JAX after one untimed call)
pass_ratio: 1.01     # cross-check pass (solved problems only): jax_cost <= pass_ratio * ipopt_cost
target_ratio: 5.0    # target: native warm Ipopt wall / MPC step >= this (median)
goal_ratio: 10.0     # goal
controller: {}       # ControllerConfig overrides (empty = the defaults of configs/controller/slerp_mpc.yaml)
robot: {}            # WheelchairParams overrides
problems: {}         # ProblemConfig overrides
ipopt:               # IpoptSettings overrides; tol matched to the MPC's refine_tol (float32 solve)
  backend: native
  tol: 1.0e-4
