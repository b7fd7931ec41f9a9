# Benchmarks (experiments/bench.py). Each section's settings live in configs/bench/<section>.yaml.
defaults:
  - bench/maps@maps
  - bench/astar@astar
  - _self_

sections: [maps, astar]
