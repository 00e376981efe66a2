"""An external optimiser through the gymnasium API: Nevergrad on viapoint/TwoLinkPlanar-v0.

Needs the extra: ``pip install 'viapoint[nevergrad]'``.  The env is all Nevergrad
sees: an action box, and a reward to maximise; ``info`` carries the verdict.
"""

import gymnasium as gym
import nevergrad as ng

import viapoint  # noqa: F401  (registers the viapoint/* ids)

planner = gym.make("viapoint/TwoLinkPlanar-v0")
_, info = planner.reset(seed=0)
start = info["initial_action"].astype(float)
parametrization = ng.p.Array(init=start).set_bounds(-1.0, 1.0).set_mutation(sigma=0.2)
parametrization.random_state.seed(1)
optimizer = ng.optimizers.registry["TwoPointsDE"](parametrization=parametrization, budget=4000)
for _ in range(optimizer.budget):
    candidate = optimizer.ask()
    # Nevergrad minimises the cost; reward() scores on this episode's task without ending it
    optimizer.tell(candidate, -planner.unwrapped.reward(candidate.value))
_, reward, _, _, info = planner.step(optimizer.recommend().value)  # the episode's one step
print(f"cost {-reward:.4f}  T {info['metrics']['duration_s']:.2f} s  "
      f"clearance {info['metrics']['clearance_m']:.3f} m  feasible {info['feasible']}")
