"""Drive the viapoint environment with pycma's ask/tell directly (no viapoint optimiser)."""

import cma
import gymnasium as gym

import viapoint  # noqa: F401  (registers the viapoint/* ids)

planner = gym.make("viapoint/TwoLinkPlanar-v0")
_, info = planner.reset(seed=0)
es = cma.CMAEvolutionStrategy(info["initial_action"], 0.2, {"bounds": [-1, 1], "seed": 1, "verbose": -9})
for _ in range(150):  # generations
    actions = es.ask()
    # reward(a) scores a candidate on this episode's task; step() would end the episode
    es.tell(actions, [-planner.unwrapped.reward(a) for a in actions])  # reward = -cost
_, reward, _, _, info = planner.step(es.result.xbest)  # the episode's one step: the plan chosen
print(f"cost {-reward:.4f}  T {info['metrics']['duration_s']:.2f} s  clearance {info['metrics']['clearance_m']:.3f} m")
