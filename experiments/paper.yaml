name: paper
description: >
  Reproduction of dos Santos, Saramago & Steffen, "Robot path planning: avoiding
  obstacles": the planar two-link arm and the 3R elbow arm, variants test1 (obstacles,
  time, position), test2 (+ mechanical power) and test3 (+ a second via point), solved
  by BFGS (the study's method; deterministic, so one run), CMA-ES and cmaes-bfgs (viapoint's
  default: CMA-ES search, then BFGS polish; three seeds each).
  test1-limits is test1 with actuator limits (ours; the study has none): the velocity
  limit, not the duration bound, then sets the minimum time, and T / T_toppra compares
  it with the time-optimal traversal of the same path.
  The time-power trade-off front is drawn by the companion sweep experiments/pareto.yaml,
  which `make run` runs next (results/pareto/report.md).
scenarios: [paper-two-link, paper-elbow]
variants:
  - {name: test1}
  - {name: test2}
  - {name: test3}
  - {name: test1-limits}
optimizers:
  - {name: bfgs}
  - {name: cmaes}
  - {name: cmaes-bfgs}
seeds: 3
compare_with: study
