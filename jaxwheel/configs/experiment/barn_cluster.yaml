# @package _global_
# BARN on a cluster: all 300 worlds x 3 seeds x the controllers below, one job per
# (controller, seed) sweep point (300 episodes each, crash-safe and resumable).
#   jaxwheel-evaluate -m +experiment=barn_cluster hydra/launcher=slurm hydra.launcher.partition=<p>
#   jaxwheel-evaluate -m +experiment=barn_cluster hydra/launcher=ray hydra.launcher.address=auto
#   jaxwheel-evaluate -m +experiment=barn_cluster hydra/launcher=local     # this machine
#   jaxwheel-aggregate dir=latest            # success/collision/timeout + BARN score, 900 each
# Re-submit the same command with hydra.sweep.dir=<that sweep> resume=true after a kill or a
# time limit: each job runs only the episodes its episodes.jsonl does not hold.
# Cost measured on this machine: docs/experiments.md "BARN on a cluster".
defaults:
  - override /robot: jackal
  - override /hydra/launcher: local

suite: suites/barn300.json
sim:
  # The Jackal's planar LiDAR and the true pose, as the BARN challenge's 2-D setup: with the
  # RS-Helios + KISS-ICP defaults every BARN episode stops after 2 s ("localization lost: KISS-ICP
  # rejected every frame", measured on barn_000/150/299 with all five controllers).
  lidar:
    model: planar
  localization: "true"
seeds: 1  # one seed per job; the seeds are a sweep axis so a job stays ~300 episodes
progress: true

hydra:
  sweeper:
    params:
      controller: slerp_mpc_barn,dwa,mppi,teb,rpp
      seed: 0,1,2
  sweep:
    dir: multirun/evaluate/${jaxwheel.run_id:}_barn_cluster
