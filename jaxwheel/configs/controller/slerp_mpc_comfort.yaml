# The SLERP-MPC for a smoother ride (issue 24, docs/comfort.md): the A* path's corners rounded by
# a 0.8 m Gaussian before the reference follows it (leaving the chair along its heading), a
# replan's few-cm back-and-forth at the chair dropped instead of following the whole path as a
# manoeuvre, the reference slowed where the path curves so it asks for <= 0.14 rad/s, and
# input-rate weight rate_w 20 (5). Other fields: the schema defaults (= slerp_mpc.yaml).
# paper_corridor (8 noisy trials, planar + true): w saturated 0.383 -> 0.033, reversals
# 6.0 -> 3.75 (target 2.0 missed), so not the default (docs/comfort.md).
defaults:
  - base_controller
  - _self_

reference:
  path_smoothing_m: 0.8
  start_wiggle_m: 0.15
  start_wiggle_rad: 0.3
  curve_turn_rate: 0.14
  curve_window_m: 0.4
weights:
  rate_w: 20.0
