# The Franka Emika Panda as viapoint models it: pybullet_data's franka_panda/panda.urdf
# (kinematics, meshes) with these inertials and limits written over its own (which give
# every link an inertia of 0.1 kg m^2 and limits wider than Franka's).
#
# Inertials: the identified, physically feasible parameters of
#   C. Gaz, M. Cognetti, A. Oliva, P. Robuffo Giordano, A. De Luca, "Dynamic Identification
#   of the Franka Emika Panda Robot With Retrieval of Feasible Parameters Using
#   Penalty-Based Optimization", IEEE RA-L 4(4):4147-4154, 2019,
# as Franka publishes them in franka_ros (Apache-2.0), franka_description/robots/common/
# inertial.yaml at commit c11f000c2737acc22ed8dfeff40555b2644a4294 (not Franka's official
# data; the hand and fingers are franka_description's CAD estimates). Each link's frame is
# franka_description's, which is pybullet_data's: origin (m) is the centre of mass in it,
# inertia (kg m^2) about the centre of mass in that frame's axes.
#
# Limits: Franka's datasheet for the Panda ("Robot and interface specifications", limits for
# Panda, frankaemika.github.io/docs/control_parameters.html), the same numbers as
# franka_description/robots/panda/joint_limits.yaml for position, velocity and torque.
#
# Friction: Gaz et al.'s identified model of the same paper, per joint
#   tau_f(qd) = amplitude / (1 + exp(-slope (qd + offset))) - amplitude / (1 + exp(-slope offset)),
# from the authors' FrankaEmikaPandaDynModel (github.com/marcocognetti/FrankaEmikaPandaDynModel,
# matlab/dyn_model_panda/get_FrictionTorque.m at commit 24d85ce4e648e2e894c832bfeee9b16711eb1a1a).
source:
  inertials: "Gaz et al., IEEE RA-L 2019, via franka_ros franka_description inertial.yaml @ c11f000"
  friction: "Gaz et al., IEEE RA-L 2019, via FrankaEmikaPandaDynModel get_FrictionTorque.m @ 24d85ce"
  limits: "Franka Emika Panda datasheet (frankaemika.github.io/docs/control_parameters.html)"
links:
  panda_link0: {mass: 0.629769, origin: [-0.041018, -0.00014, 0.049974],
                inertia: [0.00315, 0.00388, 0.004285, 8.2904e-07, 0.00015, 8.2299e-06]}
  panda_link1: {mass: 4.970684, origin: [0.003875, 0.002081, -0.04762],
                inertia: [0.70337, 0.70661, 0.0091170, -0.00013900, 0.0067720, 0.019169]}
  panda_link2: {mass: 0.646926, origin: [-0.003141, -0.02872, 0.003495],
                inertia: [0.0079620, 2.8110e-02, 2.5995e-02, -3.9250e-3, 1.0254e-02, 7.0400e-04]}
  panda_link3: {mass: 3.228604, origin: [2.7518e-02, 3.9252e-02, -6.6502e-02],
                inertia: [3.7242e-02, 3.6155e-02, 1.0830e-02, -4.7610e-03, -1.1396e-02, -1.2805e-02]}
  panda_link4: {mass: 3.587895, origin: [-5.317e-02, 1.04419e-01, 2.7454e-02],
                inertia: [2.5853e-02, 1.9552e-02, 2.8323e-02, 7.7960e-03, -1.3320e-03, 8.6410e-03]}
  panda_link5: {mass: 1.225946, origin: [-1.1953e-02, 4.1065e-02, -3.8437e-02],
                inertia: [3.5549e-02, 2.9474e-02, 8.6270e-03, -2.1170e-03, -4.0370e-03, 2.2900e-04]}
  panda_link6: {mass: 1.666555, origin: [6.0149e-02, -1.4117e-02, -1.0517e-02],
                inertia: [1.9640e-03, 4.3540e-03, 5.4330e-03, 1.0900e-04, -1.1580e-03, 3.4100e-04]}
  panda_link7: {mass: 7.35522e-01, origin: [1.0517e-02, -4.252e-03, 6.1597e-02],
                inertia: [1.2516e-02, 1.0027e-02, 4.8150e-03, -4.2800e-04, -1.1960e-03, -7.4100e-04]}
  panda_hand: {mass: 0.73, origin: [-0.01, 0.0, 0.03], inertia: [0.001, 0.0025, 0.0017, 0.0, 0.0, 0.0]}
  panda_leftfinger: {mass: 0.015, origin: [0.0, 0.0, 0.0],
                     inertia: [2.375e-06, 2.375e-06, 7.5e-07, 0.0, 0.0, 0.0]}
  panda_rightfinger: {mass: 0.015, origin: [0.0, 0.0, 0.0],
                      inertia: [2.375e-06, 2.375e-06, 7.5e-07, 0.0, 0.0, 0.0]}
# per planned joint, panda_joint1 .. panda_joint7
limits:
  lower: [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]  # rad
  upper: [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]
  velocity: [2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100]  # rad/s
  acceleration: [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]  # rad/s^2
  jerk: [7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0]  # rad/s^3
  torque: [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]  # N m
  torque_rate: [1000.0, 1000.0, 1000.0, 1000.0, 1000.0, 1000.0, 1000.0]  # N m / s
# per planned joint: N m, s/rad, rad/s
friction:
  amplitude: [0.54615, 0.87224, 0.64068, 1.2794, 0.83904, 0.30301, 0.56489]
  slope: [5.1181, 9.0657, 10.136, 5.5903, 8.3469, 17.133, 10.336]
  offset: [0.039533, 0.025882, -0.04607, 0.036194, 0.026226, -0.021047, 0.0035526]
