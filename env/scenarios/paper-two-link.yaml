name: paper-two-link
description: >
  The study's planar 2R arm in a vertical plane (dos Santos, Saramago & Steffen):
  swing the end effector from (1.99, 0, 0) to (0, 1.99, 0) past two point obstacles.
robot: two-link-planar
gravity: [0.0, -9.81, 0.0]          # interp.: the arm moves in the vertical x-y plane
start:
  position: [1.99, 0.0, 0.0]
  branch: [0, 1]                    # theta2 > 0
goal: [0.0, 1.99, 0.0]
reference_duration: 10.0
samples: 50
obstacles:
  - {type: point, position: [1.75, 1.0, 0.0]}
  - {type: point, position: [1.75, -0.5, 0.0]}
variants:
  test1: {weights: {obstacle: 1, time: 1, power: 0, position: 1}, via_points: 1}
  test2: {weights: {obstacle: 1, time: 1, power: 1, position: 1}, via_points: 1}
  test3: {weights: {obstacle: 1, time: 1, power: 1, position: 1}, via_points: 2}
  test1-limits:                     # test1 with actuator limits (ours: the study gives none)
    {weights: {obstacle: 1, time: 1, power: 0, position: 1}, via_points: 1,
     velocity_limits: [0.25, 0.25], torque_limits: [250.0, 80.0]}
