# jaxwheel-chair-sim: a simulated WHILL Model CR/CR2 (fields documented in jaxwheel/bridge/config.py).
defaults:
  - base_chair_sim
  - _self_

map_yaml: ""               # true world; "" = empty 20 m square
empty_world_m: 20.0
empty_world_resolution: 0.05
start_pose: [0.0, 0.0, 0.0]
wheel_radius: 0.1325       # WHILL/ros_whill WHILL.h
tread: 0.496
wheel_radius_error: [0.0, 0.0] # true [right, left] wheel radius = wheel_radius x (1 + this): odometry error
limits:
  v_max_forward: 1.6667    # 6 km/h
  v_max_reverse: 0.5556    # 2 km/h
  w_max: 1.5
  accel_v: 1.0
  decel_v: 2.0
  accel_w: 2.0
  decel_w: 4.0
physics_rate_hz: 200.0
command_timeout_s: 0.3
speed_filter_tau_s: 0.05
start_powered: true
battery_level: 90
link_path: ""
scan_host: 127.0.0.1       # loopback only
scan_port: 0               # 0 = a free port, printed on stdout
scan_rate_hz: 10.0
lidar:
  n_beams: 360
  range_max: 10.0
  noise_std: 0.01
  model: planar            # helios: RS-Helios 5515 point clouds (jaxwheel.sim.helios), 10 Hz at scan_rate_hz 10
seed: 0
corrupt_probability: 0.0
status_interval_s: 0.0
realtime_priority: 0       # 1..99 = SCHED_FIFO (the real chair's controller is not starved either)
