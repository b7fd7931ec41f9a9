# @package _global_
# BARN (the challenge's 50-world sample, its success rules in the suite file) with the Jackal.
#   python experiments/evaluate.py -m +experiment=barn
#   python experiments/aggregate.py dir=latest          # success/collision/timeout + BARN score
# All 300 worlds: suite=suites/barn300.json.
defaults:
  - override /robot: jackal
  - override /hydra/launcher: local

suite: suites/barn50.json
sim:
  # The planar LiDAR and the true pose, as the README's BARN row and experiment/barn_cluster: with
  # the RS-Helios + KISS-ICP defaults every BARN episode stops after 2 s ("localization lost").
  lidar:
    model: planar
  localization: "true"
seeds: 1
progress: true  # one line per episode per job: [job 3] 12/18 episodes, last: ...

hydra:
  sweeper:
    params:
      controller: slerp_mpc,slerp_mpc_barn,mppi,dwa
  sweep:
    dir: multirun/evaluate/${jaxwheel.run_id:}_barn
