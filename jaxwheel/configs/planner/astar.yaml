# Global planner: optimal 8-connected A* on the inflated Nav2 costmap, then a cost-aware shortcut,
# gradient smoothing and resampling, then (when turning in place at the goal is not free) the
# heading-aware final approach (schema: jaxwheel.planning.config.PlannerConfig / ApproachConfig;
# every field documented there). Values equal the schema defaults.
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
  string_pull: false          # then clearance-keeping string pulling between manoeuvres (docs/comfort.md)
  string_pull_clearance_m: 0.25   # it keeps min(the stretch's clearance, this) (inf: the former)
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
approach:                     # jaxwheel.planning.approach: Hybrid-A* for the last metres
  enabled: true
  search_radius_m: 3.0          # half-size of the square searched around the goal
  xy_resolution_m: 0.1          # closed-set lattice
  heading_bins: 72              # 5 degrees
  primitive_length_m: 0.2
  max_curvature: 1.0            # 1/m (w = 0.2 rad/s at the 0.2 m/s reverse limit)
  n_curvatures: 5               # odd, straight included
  reverse: true                 # (never for a robot with v_min >= 0: approach.drivable_settings)
  rotate_in_place: true
  rotation_step_bins: 3         # 15 degree in-place turns
  reverse_penalty: 1.5          # cost multiplier of backward driving
  switch_penalty_m: 0.5         # per change of driving direction
  rotation_cost_m_per_rad: 0.5
  preferred_clearance_m: 0.3    # closer costs up to (1 + clearance_weight) x
  clearance_weight: 1.0
  turn_clearance_weight: 0.0    # arcs/rotations below the preferred clearance cost more again
  obstacle_heuristic: false     # true: 2-D obstacle-aware distance (the passage search's)
  direct_join: false            # true: joins interpolate position + heading (passage search's)
  direct_join_lateral_ratio: 0.5  # a direct join's sideways offset <= this x its length along
  clearance_m: 0.05             # covering circles (the MPC's measure) = its safety margin
  goal_min_clearance_m: 0.01    # near the goal: min(clearance_m, floor + slope * distance)
  goal_clearance_slope: 0.05
  footprint_circles: 0          # 0 = the robot's (the MPC's) covering circles
  join_tolerance_m: 0.1
  join_heading_tolerance_rad: 0.1
  arrival_heading_tolerance_rad: 0.3
  max_expansions: 30000
passages:                     # jaxwheel.planning.passages: verdict + Hybrid-A* through narrow spots
  enabled: true
  # passable: width >= footprint width + 2 x this; the controller's creep-speed margin when it has
  # one (controller.safety.min_margin), else the schema's default (baselines, a standalone planner)
  min_margin_m: ${oc.select:controller.safety.min_margin,0.03}
  max_reroutes: 3               # too-narrow passages closed and A* rerun before the verdict
  width_probe_m: 2.0
  narrow_clearance_m: 0.10      # path poses whose exact rectangle keeps less are re-searched
  window_before_m: 2.0
  window_after_m: 1.0
  search_margin_m: 1.0
  preferred_clearance_m: 0.10
  clearance_weight: 2.0
  turn_clearance_weight: 10.0   # turning in the tight part costs more: align before the door
  rotation_cost_m_per_rad: 1.5  # in-place turns cost more than in the approach: only if needed
  max_expansions: 40000
