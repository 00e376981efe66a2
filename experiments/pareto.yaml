name: pareto
description: >
  Time against mechanical power, two ways. The weighted sum sweeps the power weight
  over three decades (time and position weights 1, two via points); the
  epsilon-constraint fronts hold the duration at ten values from the shortest allowed
  (0.5 T_ref) to 2 T_ref and minimise power there, with one and two via points. The
  obstacle term is the same barrier in both (weight 0.001: it keeps plans clear of the
  obstacles without trading clearance against power), and BFGS and CMA-ES each give
  their own fronts. Every collision-free, on-target plan is a candidate point; the
  non-dominated ones form the fronts, drawn beside the physical bound dPE^2/(nT).
scenarios: [paper-two-link, paper-elbow]
variants:
  - name: front
    weights: {obstacle: 0.001, time: 1, position: 1, power: [0, 0.1, 0.3, 1, 3, 10, 30]}
    via_points: 2
  - name: epsilon-1via
    weights: {obstacle: 0.001, time: 0, power: 1, position: 1}
    via_points: 1
    front: {points: 10, longest: 2.0, restarts: 1}
  - name: epsilon-2via
    weights: {obstacle: 0.001, time: 0, power: 1, position: 1}
    via_points: 2
    front: {points: 10, longest: 2.0, restarts: 1}
optimizers:
  - {name: bfgs}
  - {name: cmaes}
seeds: 1
