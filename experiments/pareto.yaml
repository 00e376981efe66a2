name: pareto
description: >
  Time against mechanical power, two ways. The weighted sum sweeps the power weight
  over three decades (time and position weights 1, two via points); the
  epsilon-constraint fronts hold the duration at ten values from the shortest allowed
  (0.5 T_ref) to 2 T_ref and minimise power there, with one and two via points (BFGS and
  CMA-ES each give their own) and with four and eight (BFGS, each point also started from
  the two-via-point front's spline sampled at Chebyshev-placed knots). The obstacle term
  is the same barrier in all of them (weight 0.001: it keeps plans clear of the obstacles
  without trading clearance against power). Every collision-free, on-target plan is a
  candidate point; the non-dominated ones form the fronts, drawn beside the physical bound
  dPE^2/(nT) and the optimal-control optimum of f3 at each duration (collocation, extrapolated
  from N/2 and N intervals, N = 400 on the two-link arm and 100 on the elbow; two starts).
scenarios: [paper-two-link, paper-elbow]
variants:
  - name: front
    weights: {obstacle: 0.001, time: 1, position: 1, power: [0, 0.1, 0.3, 1, 3, 10, 30]}
    via_points: 2
  - name: epsilon-1via
    weights: {obstacle: 0.001, time: 0, power: 1, position: 1}
    via_points: 1
    front:
      points: 10
      longest: 2.0
      restarts: 1
      # the elbow's program is four times the two-link arm's: on 100 intervals its optimum is within
      # 0.03 % of 200's at 8 of the 10 durations, 0.3-0.6 % below it at 4.1 and 4.8 s (a bound the lower)
      optimal_control: &optimum {intervals: {paper-two-link: 400, paper-elbow: 100}, starts: 2}
  - name: epsilon-2via
    weights: {obstacle: 0.001, time: 0, power: 1, position: 1}
    via_points: 2
    front: {points: 10, longest: 2.0, restarts: 1, optimal_control: *optimum}
  - name: epsilon-4via
    # every start of these fronts is a good plan already (a neighbour's, the 2-via front's): no
    # obstacle-free warm start, and each solve ends when 30 gradient evaluations lowered the cost by < 1e-5
    # of itself (the last 20-30 % of a run's evaluations crept by 1e-7 at a time)
    weights: {obstacle: 0.001, time: 0, power: 1, position: 1}
    via_points: 4
    front: {points: 10, longest: 2.0, restarts: 1, seeded_from: 2, optimal_control: *optimum}
    optimizers: [&polish {name: bfgs, options: {warm_start: false, stall_tolerance: 1.0e-5, stall_window: 30}}]
  - name: epsilon-8via
    weights: {obstacle: 0.001, time: 0, power: 1, position: 1}
    via_points: 8
    front: {points: 10, longest: 2.0, restarts: 1, seeded_from: 2, optimal_control: *optimum}
    optimizers: [*polish]
optimizers:
  - {name: bfgs}
  - {name: cmaes}
seeds: 1
