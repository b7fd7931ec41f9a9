# jaxwheel-bridge: the exported controller on a WHILL Model CR/CR2 (fields: jaxwheel/bridge/config.py).
defaults:
  - base_bridge
  - _self_

port: ""                   # /dev/ttyUSB0 on the chair, or the simulator's pty / link_path
artifact: deploy_artifact  # written by jaxwheel-export
control_rate_hz: 20.0      # must equal the artifact's
stream_interval_ms: 20     # data set 1 from the chair every 20 ms
odometry_max_wheel_speed_mps: 2.5  # faster wheel travel = a corrupt frame that passed the checksum
serial_timeout_s: 0.02
frame_stale_s: 0.1
plan_rate_hz: 2.0          # mapping + A* off the control thread
blocked_check_m: 4.0       # m of a final manoeuvre checked for new obstacles (only then replanned)
scan_host: 127.0.0.1       # loopback only
scan_port: 0               # the LiDAR publisher's port (0 = none; set: watched with watchdog.scan_stale_s)
initial_pose: [0.0, 0.0, 0.0] # where odometry starts (the odom frame = the map frame here)
goal: []                   # [x, y, theta] in the odom frame, or send {"goal": [...]} to goal_port
goal_host: 127.0.0.1
goal_port: 0
planner_yaml: ""           # "" = PlannerConfig defaults
moved_goal_clearance_m: 0.10 # a goal in collision moves to a pose whose footprint circles keep this
chair_command_timeout_s: 0.3 # the chair keeps its last command this long with the link down...
chair_decel_mps2: 2.0      # ...then brakes at this: bounds the travel odometry integrates over an outage
watchdog:
  odom_stale_periods: 3.0  # stop when no data set 1 for > 3 control periods
  scan_stale_s: 1.0        # stop when no scan for > 1 s (must be > 0 with a scan_port)
  overrun_periods: 1.0     # stop when one controller step takes longer than a period
  resume_after_s: 0.5
  reconnect_interval_s: 0.5
localization:              # KISS-ICP in the planner process, REP-105 map->odom (jaxwheel.sim.localization)
  mode: auto               # auto = on point-cloud frames (3-D LiDAR), off on planar scans; lidar = on both; odometry = off
  voxel_size_m: 0.2
  max_points_per_voxel: 20
  max_range_m: 20.0
  fixed_threshold_m: 0.05  # null = KISS-ICP's adaptive threshold
  initial_threshold_m: 2.0
  min_motion_m: 0.1
  max_iterations: 500
  convergence: 1.0e-4
  threads: 1
  self_filter_margin_m: 0.05
  height_band_m: [0.1, 2.0] # base_link band registered (floor and ceiling carry no x/y/yaw)
  flatten: true
  downsample: shuffle
  max_jump_m: 0.25         # a correction farther from the odometry guess is rejected (wheel odometry, an event)
  max_jump_rad: 0.2
  min_points: 30
  min_overlap: 0.3         # a registration with less of the frame on the map failed: rejected
  max_fallback_s: 2.0      # rejected this long in a row: localisation lost, the chair stops until a new goal
map:
  prior_map_yaml: ""
  width_m: 12.0            # 240 x 240 cells: must equal the artifact's sdf_shape
  height_m: 12.0
  resolution: 0.05
  origin: [-6.0, -6.0, 0.0]
bag_path: ""               # rosbag2 dir; an existing one is kept, the run writes <bag_path>_1, ...
bag_split_s: 30.0          # complete MCAP files of 30 s, metadata.yaml rewritten after each
bag_flush_s: 1.0           # the file in progress flushed every 1 s (jaxwheel-bag-repair recovers it)
stats_path: ""             # stats JSON; an existing file is kept, the run writes <stem>_1.json, ...
stats_flush_s: 5.0         # stats rewritten atomically this often and at exit
guardian:                  # a separate process stops + releases the chair if the bridge dies or hangs
  enabled: true
  heartbeat_timeout_s: 0.5 # no control tick for this long = hung bridge
  dying_check_s: 0.1       # a heartbeat this late: stop at once if the bridge is exiting (killed)
  retry_s: 2.0             # keep trying to open the serial port this long
ros2:                      # ROS 2 topics over DDS (cyclonedds; no ROS installation): docs/ros2.md
  enabled: false
  domain_id: 0             # ROS_DOMAIN_ID
  interface: ""            # network interface (name or address) for DDS; "" = cyclonedds' choice
  peers: []                # unicast discovery peers (no multicast): ["192.168.1.20", "host:7410"]
  sensor: scan             # scan (LaserScan) | points (PointCloud2) | none (the scan socket: scan_port)
  scan_topic: /scan
  points_topic: /points
  odom_topic: /odom        # published; with cmd_vel_out the odometry input instead
  goal_topic: /goal_pose   # PoseStamped (RViz "2D Goal Pose", Foxglove)
  cmd_vel_out: false       # true: publish Twist on cmd_vel_topic, no serial link (a ROS WHILL driver owns it)
  cmd_vel_topic: /cmd_vel
  map_topic: /map          # "" turns a topic off
  plan_topic: /plan
  local_plan_topic: /local_plan
  via_points_topic: /via_points
  diagnostics_topic: /diagnostics
  map_frame: map
  odom_frame: odom
  base_frame: base_link
  lidar_frame: lidar
  poll_rate_hz: 100.0      # input samples taken this often (the ROS 2 thread)
  publish_rate_hz: 20.0    # /tf, /odom, /local_plan, /via_points
  diagnostics_rate_hz: 1.0
  goal_min_interval_s: 0.2 # goals taken at most this often; the latest within wins
  goal_max_abs_z_m: 0.5
max_run_s: 0.0
exit_on_arrival: false
debug_controller_delay_s: 0.0
status_interval_s: 0.0
switch_interval_s: 0.0005
startup_timeout_s: 30.0
xla_threads: 1             # XLA intra-op threads (the step still runs on XLA's own threads)
realtime_priority: 0       # 1..99 = SCHED_FIFO for the control path (needs CAP_SYS_NICE); 0 = off
startup_nice: -10          # nice while starting, bridge + planner process (needs CAP_SYS_NICE); 0 = off
planner_nice: 10           # the planner process after its first plan: the control loop wins the CPU
loop_nice: -10             # control path (control, serial, XLA threads) + session while running; 0 = off
gc_freeze: true            # gc.freeze() the start-up heap: collections only scan new objects
slow_cycle_fraction: 0.5   # ticks whose command left later than this many periods go in the stats
cpu_async_dispatch: true   # JAX default (false: synchronous dispatch; no gain measured here)
