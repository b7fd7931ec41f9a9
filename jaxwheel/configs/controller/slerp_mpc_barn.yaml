# SLERP-MPC for BARN's Jackal, whose footprint already carries BARN's 0.1 m padding
# (configs/robot/jackal.yaml): the wheelchair's obstacle and safety margins (0.08 / 0.05 m) on
# top of it refuse most of BARN's narrow gaps. Margins chosen on the tuning sample
# (suites/barn_tune50.json, disjoint from the test sample barn50.json; 2026-12-17, one seed):
# success 0.56 with 0.08 / 0.05, 0.58 with 0.04 / 0.02, 0.84 with 0.02 / 0.01 and with 0.01 / 0.
# Other fields: the schema defaults (= slerp_mpc.yaml).
defaults:
  - base_controller
  - _self_

cost:
  obstacle_margin: 0.02
  min_obstacle_margin: 0.02   # the same at every speed (the margins were tuned fixed)
safety:
  margin: 0.01
  min_margin: 0.01
