# The SLERP-MPC following a smoothed path (issue 24, docs/comfort.md): the A* path's corners
# rounded by a 0.8 m Gaussian before the reference follows it. Other fields: the schema defaults
# (= slerp_mpc.yaml). Measured on paper_corridor (8 noisy trials) in docs/comfort.md; not yet the
# default: the public suite and narrow48 are to be re-measured with it first.
defaults:
  - base_controller
  - _self_

reference:
  path_smoothing_m: 0.8
