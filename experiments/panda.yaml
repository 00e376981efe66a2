name: panda
description: >
  The Franka Panda 7-DoF (pybullet_data model, URDF velocity and torque limits) placing
  its gripper in a shelf compartment past the side panel (panda-shelf) and moving it
  low over a table past a box (panda-table): the study's criteria on a second real
  robot, BFGS against CMA-ES and cmaes-bfgs (the default).
scenarios: [panda-shelf, panda-table]
variants:
  - {name: avoid}
  - {name: balanced}
optimizers:
  - {name: bfgs}
  - {name: cmaes}
  - {name: cmaes-bfgs}
seeds: 2
