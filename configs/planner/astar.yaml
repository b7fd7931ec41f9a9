# Global planner: optimal 8-connected A* on the inflated Nav2 costmap, then a cost-aware shortcut,
# gradient smoothing and resampling (schema: jaxwheel.planning.config.PlannerConfig; every field
# documented there). Values equal the schema defaults.
defaults:
  - base_planner
  - _self_

heuristic: octile             # octile | euclidean (paper eq. 3); both x min cell cost, optimal
cost_weight: 2.0              # traversal = 1 + cost_weight * cost / 252 (Nav2 Smac 2D form)
allow_unknown: true           # unknown (255) cells: free (true) or impassable (false)
start_goal_policy: nearest_free   # error | nearest_free
nearest_free_radius_m: 0.5
spacing_m: 0.05
smoothing:
  shortcut: true
  shortcut_cost_rtol: 0.0
  shortcut_max_length_m: 5.0
  iterations: 50
  weight_data: 0.1
  weight_smooth: 0.3
  check_step_cells: 0.25
costmap:
  inflation_radius: 1.0
  cost_scaling_factor: 3.0
  unknown_policy: free
  lethal_threshold: 50
