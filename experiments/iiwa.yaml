name: iiwa
description: >
  The KUKA iiwa 7-DoF reach past a sphere and a box (scenario iiwa-reach): the
  study's criteria on a real robot model, BFGS against CMA-ES and cmaes-bfgs (the default).
scenarios: [iiwa-reach]
variants:
  - {name: avoid}
  - {name: balanced}
optimizers:
  - {name: bfgs}
  - {name: cmaes}
  - {name: cmaes-bfgs}
seeds: 2
budget: 2000
