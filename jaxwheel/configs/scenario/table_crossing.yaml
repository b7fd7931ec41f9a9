# @package _global_
# A table across the direct route (issue 20): its top (z 0.72-0.76 m) spans y -0.9..0.9 m at
# x 3.4-4.2 m in an empty 9 m x 5 m room, on four 3 cm legs. The chair's seat and armrests
# (0.75 m, sim.body) hit the top; its footrest (0.30 m) passes under. The RS-Helios
# (sim.lidar.model=helios) sees the top; the planar scan's plane at the mount height (0.8 m)
# cuts neither the top nor the legs (below 0.72 m), so the planar ablation drives into it.
# World: jaxwheel.sim.worlds.sensing_room().
name: table_crossing
start: [0.5, 0.0, 0.0]
goal: [7.2, 0.0, 0.0]
map:
  path: worlds/sensing_room.yaml
objects3d:
  - {type: box, center: [3.8, 0.0], size: [0.8, 1.8], yaw: 0.0, z: [0.72, 0.76]}
  - {type: cylinder, center: [3.45, -0.85], radius: 0.03, z: [0.0, 0.72]}
  - {type: cylinder, center: [3.45, 0.85], radius: 0.03, z: [0.0, 0.72]}
  - {type: cylinder, center: [4.15, -0.85], radius: 0.03, z: [0.0, 0.72]}
  - {type: cylinder, center: [4.15, 0.85], radius: 0.03, z: [0.0, 0.72]}
