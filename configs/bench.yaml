# Benchmarks (experiments/bench.py). Each section's settings live in configs/bench/<section>.yaml.
defaults:
  - bench/astar@astar
  - _self_

sections: [astar]
