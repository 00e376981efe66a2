name: panda-shelf
description: >
  Franka Panda (pybullet_data model) placing its gripper in a shelf compartment to its
  left: the straight joint-space motion sweeps the gripper through the shelf's side panel.
robot: franka-panda
gravity: [0.0, 0.0, -9.81]
start:
  configuration: [0.0, -0.6, 0.0, -2.2, 0.0, 1.6, 0.785]
goal: [0.1, 0.55, 0.35]
reference_duration: 4.0
samples: 50
collision_oversampling: 2
obstacles:
  - {type: box, position: [0.40, 0.26, 0.42], half_extents: [0.06, 0.015, 0.15]}   # side panel
  - {type: box, position: [0.10, 0.76, 0.42], half_extents: [0.14, 0.015, 0.18]}   # back panel
  - {type: box, position: [0.10, 0.60, 0.24], half_extents: [0.14, 0.14, 0.01]}    # bottom board
variants:
  avoid: {weights: {obstacle: 1, time: 1, power: 0, position: 1}, via_points: 3}
  balanced: {weights: {obstacle: 1, time: 1, power: 1, position: 1}, via_points: 2}
