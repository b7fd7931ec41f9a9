# The SLERP-MPC for speed (issue 19: closed loop >= 20x real time): one refined start, the warm
# start (the previous solution shifted; the reference follower when cold), and no sampled
# candidates; the fixed ones (reference follower, brake, turns in place) still compete
# unrefined. Other fields: the schema defaults (= slerp_mpc.yaml).
# Measured 2026-12-20, planar LiDAR + true pose, back to back with slerp_mpc (CPU time):
#   paper_corridor 8 seeds, start noise 0.05: 8/8 reached, 0 collisions, min clearance 0.090 m;
#     realtime_factor_cpu pooled 21.0x and 21.4x (medians 21.8, 22.4; episodes 15.1-29.6) vs
#     15.1x and 16.0x in two back-to-back pairs; controller stage 1.6 vs 3.8 ms a step; but 3
#     controller safe stops ("no progress for 8 s", goal re-sent) vs 2, 312 vs 284 s driven;
#   public 17 episodes: 17/17, 0 collisions, median 23.7x vs 15.5x (pooled 13.3 vs 10.9: the
#     planner's passage searches dominate some episodes), 2 safe stops vs 1.
# With the simulator's default sensing (RS-Helios + KISS-ICP) it is worse: paper_corridor 7/8
#   (seed 4: safe stop, "no progress for 8 s"), 5 controller safe stops vs 1, 9.4x vs 8.3x
#   (sensing and localisation are ~6 ms of a step there). So: for the planar scan + true pose.
# Not the default: `jaxwheel-bench sections=[ipopt]` (30 warm problems, 27 solved by Ipopt) puts
# 78 % of its solutions within 1 % of Ipopt's (median gap +0.12 %), slerp_mpc's 100 % (-0.002 %);
# its step there 1.06 ms vs 5.82 ms (same host, back to back).
defaults:
  - base_controller
  - _self_

solver:
  n_samples: 0
  n_refine: 1
