# The SLERP-MPC for speed (issue 19: closed loop >= 20x real time): one refined start, the warm
# start (the previous solution shifted; the reference follower when cold), and no sampled
# candidates; the fixed ones (reference follower, brake, turns in place) still compete
# unrefined. Other fields: the schema defaults (= slerp_mpc.yaml).
# Measured 2026-12-20, planar LiDAR + true pose, back to back with slerp_mpc (CPU time):
#   paper_corridor 8 seeds, start noise 0.05: 8/8 reached, 0 collisions, min clearance 0.090 m;
#     realtime_factor_cpu pooled 21.0x (median 21.8, 15.1-26.8) vs 15.1x (median 15.6); but 3
#     controller safe stops ("no progress for 8 s", goal re-sent) vs 2, 312 vs 284 s driven;
#   public 17 episodes: 17/17, 0 collisions, median 23.7x vs 15.5x (pooled 13.3 vs 10.9: the
#     planner's passage searches dominate some episodes), 2 safe stops vs 1.
# Not the default: on bench.py's warm Ipopt problems only 78 % of its solutions are within 1 % of
# Ipopt's (100 % with n_refine 4 and 256 samples; docs/ipopt.md, quiet host).
defaults:
  - base_controller
  - _self_

solver:
  n_samples: 0
  n_refine: 1
