name: iiwa-reach
description: >
  KUKA LBR iiwa 7-DoF (pybullet_data model) swinging its flange from the right to
  the left of its base. A sphere on the straight joint-space motion's tool path and
  a box in the way of its forearm: the initial trajectory hits both.
robot: kuka-iiwa
gravity: [0.0, 0.0, -9.81]
start:
  configuration: [-1.2, 0.7, 0.0, -1.3, 0.0, 1.1, 0.0]
goal: [0.45, 0.45, 0.55]
reference_duration: 4.0
samples: 50
collision_oversampling: 2         # on the initial motion no point moves 2 cm between fine samples
obstacles:
  - {type: sphere, position: [0.62, 0.0, 0.48], radius: 0.06}
  - {type: box, position: [0.36, 0.25, 0.78], half_extents: [0.05, 0.05, 0.1]}
variants:
  avoid: {weights: {obstacle: 1, time: 1, power: 0, position: 1}, via_points: 3}
  balanced: {weights: {obstacle: 1, time: 1, power: 1, position: 1}, via_points: 2}
