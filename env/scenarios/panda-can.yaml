name: panda-can
description: >
  Franka Panda taking a can from a shelf turned 35 degrees towards it: a horizontal grasp
  (the gripper's approach axis level and pointing into the shelf, its fingers closing
  sideways) at the front can, between the two cans beside it and the one behind, inside a
  compartment of two boards, two sides and a back.  The can to be taken is the goal, not
  an obstacle.  The straight joint-space motion from the start sweeps the hand through the
  shelf's top board.
robot: franka-panda
gravity: [0.0, 0.0, -9.81]
start:
  configuration: [0.0, -0.6, 0.0, -2.2, 0.0, 1.6, 0.785]
goal:
  position: [0.5079, 0.3556, 0.6200]               # the can's centre, where the fingers close
  orientation: [0.6744, 0.2126, 0.6744, -0.2126]   # tool z along the shelf's depth, x up
  position_tolerance: [0.01, 0.01, 0.01]           # full side lengths (m), base axes
  orientation_tolerance: [0.05, 0.05, 0.05]        # X-Y-Z Euler angles of R_goal^T R_tool (rad)
reference_duration: 4.0
samples: 50
collision_oversampling: 2
obstacles:   # the shelf turned by yaw 0.610865 rad (35 degrees) about its centre [0.5243, 0.3671]
  - {type: box, position: [0.5243, 0.3671, 0.5500], half_extents: [0.16, 0.27, 0.01], rpy: [0.0, 0.0, 0.610865]}   # bottom board
  - {type: box, position: [0.5243, 0.3671, 0.8700], half_extents: [0.16, 0.27, 0.01], rpy: [0.0, 0.0, 0.610865]}   # top board
  - {type: box, position: [0.6635, 0.4646, 0.7100], half_extents: [0.01, 0.27, 0.17], rpy: [0.0, 0.0, 0.610865]}   # back panel
  - {type: box, position: [0.3751, 0.5801, 0.7100], half_extents: [0.16, 0.01, 0.17], rpy: [0.0, 0.0, 0.610865]}   # left side
  - {type: box, position: [0.6734, 0.1541, 0.7100], half_extents: [0.16, 0.01, 0.17], rpy: [0.0, 0.0, 0.610865]}   # right side
  - {type: cylinder, position: [0.4636, 0.4711, 0.6200], radius: 0.033, length: 0.12}   # can on the left
  - {type: cylinder, position: [0.6013, 0.2745, 0.6200], radius: 0.033, length: 0.12}   # can on the right
  - {type: cylinder, position: [0.6062, 0.4244, 0.6200], radius: 0.033, length: 0.12}   # can behind
variants:
  avoid: {weights: {obstacle: 1, time: 1, power: 0, position: 1}, via_points: 4}
  balanced: {weights: {obstacle: 1, time: 1, power: 1, position: 1}, via_points: 2}
camera: {yaw: -25.0, pitch: -25.0}   # from behind the robot, into the compartment
