# The SLERP-MPC for a smoother ride (issue 24, docs/comfort.md): the A* path's corners rounded by
# a 0.8 m Gaussian before the reference follows it, and input-rate weight rate_w 20 (5). Other
# fields: the schema defaults (= slerp_mpc.yaml). Measured on paper_corridor (8 noisy trials) in
# docs/comfort.md; not the default yet: narrow48 is to be re-measured with it first.
defaults:
  - base_controller
  - _self_

reference:
  path_smoothing_m: 0.8
weights:
  rate_w: 20.0
