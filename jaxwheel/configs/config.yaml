# Shared base of every app (navigate, evaluate, ...). Scenario files (package _global_) set
# name/start/goal/goals/map.path and may add sim.disturbances and sim.people.
defaults:
  - robot: whill_c2
  - map: default
  - planner: astar
  - controller: slerp_mpc
  - sim: default
  - scenario: paper_corridor
  - tracking: none  # tracking=mlflow: one MLflow run per job (jaxwheel/tracking.py)
  - _self_

seed: 0
# ??? = "set by the scenario or on the command line": a missing value here never overrides the
# scenario's (config.yaml's own keys merge last). Unset name -> "episode", unset goals -> [goal].
name: ???
start: ???
goal: ???
# goals: [[x, y, theta], ...]  a goal sequence (the user sends the next goal after arrival)
goals: ???
# objects3d: [{type: box, center: [x, y], size: [sx, sy], yaw: a, z: [z_min, z_max]},
#             {type: cylinder, center: [x, y], radius: r, z: [z_min, z_max]}, ...]
# 3-D objects beyond the map (table tops, kerbs: jaxwheel.sim.objects3d); the map's cells stay walls.
objects3d: ???
