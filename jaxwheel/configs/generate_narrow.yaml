# jaxwheel-generate-narrow [narrow.seed=0] [narrow.per_family=12] [out=<dir>]
# Narrow scenarios with feasibility proofs -> maps + a suite JSON (jaxwheel.sim.narrow).
defaults:
  - robot: whill_c2   # the footprint the proofs are for
  - _self_

out: null     # output directory; null = the run directory (outputs/generate_narrow/<run id>)
suite: null   # the suite JSON; null = <out>/suite.json
maps: null    # the maps' directory; null = <out>/maps

narrow:       # jaxwheel.sim.narrow.NarrowConfig (every field and its range documented there)
  seed: 0
  families: [door, side_door, corner_door, office_gap]
  per_family: 12
  infeasible_per_family: 2      # of per_family: passage width from infeasible_width_m
  infeasible_width_m: [0.45, 0.60]
  resolution_m: 0.05
  end_clearance_m: 0.2          # exact footprint clearance of start and goal
  attempts: 50
  time_limit_base_s: 60.0       # time limit = base + per_m x proof length (infeasible: distance)
  time_limit_per_m_s: 10.0
  door:
    width_m: [0.70, 1.00]
    wall_m: [0.10, 0.20]
    room_depth_m: 3.0
    room_height_m: 5.0
    door_offset_m: 0.3
    lateral_offset_m: 1.5
    heading_deg: 60.0
    start_distance_m: [1.6, 2.2]
    goal_distance_m: [1.2, 2.0]
    goal_offset_m: 1.0
    goal_heading_deg: 30.0
  side_door:
    corridor_width_m: [1.4, 1.8]
    width_m: [0.80, 1.00]
    corner_distance_m: [0.3, 0.6]   # unused by side_door
    wall_m: [0.10, 0.20]
    corridor_length_m: 6.0
    room_width_m: 3.5
    room_depth_m: 3.0
    door_x_m: [3.5, 4.0]
    start_x_m: [0.8, 1.4]
    start_heading_deg: 20.0
    goal_distance_m: [1.2, 2.0]
    goal_heading_deg: 30.0
  corner_door:
    corridor_width_m: [1.4, 1.8]
    width_m: [0.80, 1.00]
    corner_distance_m: [0.3, 0.6]   # far jamb to the corridor's (and room's) end wall
    wall_m: [0.10, 0.20]
    corridor_length_m: 6.0
    room_width_m: 3.5
    room_depth_m: 3.0
    door_x_m: [3.5, 4.0]            # unused by corner_door
    start_x_m: [0.8, 1.4]
    start_heading_deg: 20.0
    goal_distance_m: [1.2, 2.0]
    goal_heading_deg: 30.0
  office_gap:
    gap_m: [0.75, 0.90]
    room_m: [6.0, 4.5]
    desk_depth_m: [0.6, 0.8]
    desk_length_m: [1.0, 1.6]
    desk_jitter_m: 0.05
    extra_desks: 2
    heading_deg: 60.0
  proof:
    margin_m: 0.03              # every pose of the proof keeps this exact footprint clearance
    max_step: 3                 # lattice headings from integer vectors up to 3 (32 headings)
    sample_step_m: 0.01
    rotation_cost_m_per_rad: 0.1
    heuristic_weight: 1.0
    max_expansions: 3000000

hydra:
  run:
    dir: outputs/generate_narrow/${jaxwheel.run_id:}
  output_subdir: null
  job:
    chdir: false
