name: pareto
description: >
  Time against mechanical power: the power weight swept over three decades with the
  obstacle, time and position weights at 1, two via points, BFGS. Each collision-free,
  on-target solution is one point of the trade-off front.
scenarios: [paper-two-link, paper-elbow]
variants:
  - name: front
    weights: {obstacle: 1, time: 1, position: 1, power: [0, 0.1, 0.3, 1, 3, 10, 30]}
    via_points: 2
optimizers:
  - {name: bfgs}
seeds: 1
