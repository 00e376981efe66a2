# panda-shelf's robot, start and goal among a rotated panel and a lying cylinder (tests only)
name: panda-posed
robot: franka-panda
gravity: [0.0, 0.0, -9.81]
start:
  configuration: [0.0, -0.6, 0.0, -2.2, 0.0, 1.6, 0.785]
goal: [0.1, 0.55, 0.35]
reference_duration: 4.0
samples: 50
collision_oversampling: 2
obstacles:
  - {type: box, position: [0.40, 0.26, 0.42], half_extents: [0.06, 0.015, 0.15], rpy: [0.0, 0.2, 0.5]}
  - {type: cylinder, position: [0.30, 0.40, 0.30], radius: 0.04, length: 0.3,
     orientation: [0.0, 0.7071067811865476, 0.0, 0.7071067811865476]}
variants:
  avoid: {weights: {obstacle: 1, time: 1, power: 0, position: 1}, via_points: 1}
  balanced: {weights: {obstacle: 1, time: 1, power: 1, position: 1}, via_points: 2}
