name: paper-elbow
description: >
  The study's 3R elbow manipulator, z up, alpha1 = 1.57 as published: from
  (0.5, -1.5, 1.0) to (0.5, 1.5, 2.0). The study gives no obstacle positions; ours
  lie on or near the initial trajectory.
robot: elbow-3r
gravity: [0.0, 0.0, -9.81]
start:
  position: [0.5, -1.5, 1.0]
  branch: [-1, 0, 1]                # theta1 = atan2(y, x) < 0, theta3 > 0
goal: [0.5, 1.5, 2.0]
reference_duration: 7.0
samples: 50
obstacles:                          # interp.: not given by the study
  - {type: point, position: [1.65, 0.0, 1.5]}
  - {type: point, position: [1.2, 0.5, 1.2]}
variants:
  test1: {weights: {obstacle: 1, time: 1, power: 0, position: 1}, via_points: 1}
  test2: {weights: {obstacle: 1, time: 1, power: 1, position: 1}, via_points: 1}
  test3: {weights: {obstacle: 1, time: 1, power: 1, position: 1}, via_points: 2}
  test1-limits:                     # test1 with actuator limits (ours: the study gives none)
    {weights: {obstacle: 1, time: 1, power: 0, position: 1}, via_points: 1,
     velocity_limits: [0.4, 0.4, 0.4], torque_limits: [15.0, 25.0, 8.0]}
