# The paper's controller: Ipopt solves the MPC's NLP every cycle (jaxwheel/control/
# ipopt_controller.py). Reference, via points, cost, safety layer and recovery are slerp_mpc's
# (schema defaults = slerp_mpc.yaml); controller/cost=paper: the paper's eq. (4)-(5) terms only.
# Fields: jaxwheel/control/ipopt_config.py (IpoptMPCConfig, IpoptControlConfig).
defaults:
  - base_ipopt_mpc
  - _self_
  - cost: ours

name: ipopt_mpc
ipopt:
  backend: native             # native (CasADi expressions) | callback (JAX cost via callbacks)
  time_limit_s: 0.1           # per solve; a later solve fails the cycle
  time_clock: cpu             # cpu (the solve's thread CPU time) | wall (also Ipopt's max_wall_time)
  tol: 1.0e-6
  acceptable_tol: 0.1
  acceptable_iter: 5
  max_iter: 200
  warm_mu_init: 1.0e-4
  cold_start: follow          # follow (controls along the reference) | zeros
  shooting: multiple          # native: multiple | single | stagewise (docs/ipopt.md: multiple measured ~8x faster than single)
  max_grid_cells: 1000000     # native: larger SDF grids are a ConfigError at start-up
