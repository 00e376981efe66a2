name: panda-table
description: >
  Franka Panda (pybullet_data model) moving its gripper low over a table from right to
  left past a box standing on it: the straight joint-space motion runs the hand through
  the box; going over it or around it must keep clear of the table top.
robot: franka-panda
gravity: [0.0, 0.0, -9.81]
start:
  configuration: [-0.6, 0.2, 0.0, -2.1, 0.0, 2.3, 0.785]
goal: [0.45, 0.3, 0.22]
reference_duration: 4.0
samples: 50
collision_oversampling: 2
obstacles:
  - {type: box, position: [0.55, 0.0, 0.05], half_extents: [0.25, 0.6, 0.05]}     # table top
  - {type: box, position: [0.50, 0.0, 0.2], half_extents: [0.05, 0.05, 0.1]}      # box on it
variants:
  avoid: {weights: {obstacle: 1, time: 1, power: 0, position: 1}, via_points: 3}
  balanced: {weights: {obstacle: 1, time: 1, power: 1, position: 1}, via_points: 2}
