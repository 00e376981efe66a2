# The KUKA LBR iiwa as viapoint models it: pybullet_data's kuka_iiwa/model.urdf, whose link
# lengths (0.36 m to the shoulder, 0.42 m to the elbow) are the LBR iiwa 14 R820's, with
# KUKA's limits for that arm written over the URDF's (10 rad/s and 300 N m on every joint).
#
# Limits: KUKA's LBR iiwa brochure ("KUKA Sensitive robotics_LBR iiwa", technical data of
# the LBR iiwa 14 R820: axis ranges, maximum torques, maximum speeds), the numbers Drake's
# iiwa_description README records from it (manipulation/models/iiwa_description/README.md).
# KUKA publishes no acceleration, jerk or torque-rate limits, so none are given here.
#
# Inertials: the URDF's own (rtkg/lbr_iiwa's estimates). No identification of this arm's
# parameters was found whose frames could be checked against this URDF's, so they stay
# as loaded; the README says so.
source:
  limits: "KUKA LBR iiwa brochure, LBR iiwa 14 R820 technical data (as in Drake's iiwa_description README)"
links: {}
# per planned joint, lbr_iiwa_joint_1 .. lbr_iiwa_joint_7
limits:
  lower: [-2.96705972839, -2.09439510239, -2.96705972839, -2.09439510239, -2.96705972839, -2.09439510239,
          -3.05432619099]  # rad: +-170, 120, 170, 120, 170, 120, 175 deg
  upper: [2.96705972839, 2.09439510239, 2.96705972839, 2.09439510239, 2.96705972839, 2.09439510239,
          3.05432619099]
  velocity: [1.48352986, 1.48352986, 1.74532925, 1.30899694, 2.26892803, 2.35619449, 2.35619449]  # rad/s: 85, 85, 100, 75, 130, 135, 135 deg/s
  torque: [320.0, 320.0, 176.0, 176.0, 110.0, 40.0, 40.0]  # N m
