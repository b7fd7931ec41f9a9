# @package _global_
# A 0.08 m kerb (issue 20): 0.3 m deep at x 3.65-3.95 m, from the room's right wall (y -2.35)
# to y 1.0 m, leaving a 1.35 m way round at the left wall. Every part of the chair (sim.body)
# reaches the floor, so the kerb touches whichever section meets it. The RS-Helios sees it; the
# planar scan at 0.8 m does not. World: jaxwheel.sim.worlds.sensing_room().
name: low_step
start: [0.5, 0.0, 0.0]
goal: [7.2, 0.0, 0.0]
map:
  path: worlds/sensing_room.yaml
objects3d:
  - {type: box, center: [3.8, -0.675], size: [0.3, 3.35], yaw: 0.0, z: [0.0, 0.08]}
