"""External optimisers by name (ng:NAME) and the run's time to a feasible plan."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import viapoint  # noqa: F401  (registers the viapoint/* ids)
from viapoint.env import Problem, load_scenario, parse_scenario
from viapoint.optimizers import SolveRequest, minimize, optimizer_spec


def test_a_nevergrad_optimiser_scores_what_the_env_rewards(two_link):
    result = minimize(two_link, "ng:TwoPointsDE", budget=400, seed=3)
    assert result.evaluations == 400 and result.status == "budget"
    assert result.objective < two_link.evaluate(two_link.initial_x).objective / 10
    env = gym.make("viapoint/TwoLinkPlanar-v0")
    try:
        env.reset(seed=0)
        _, reward, *_ = env.step(result.z.astype(np.float32).astype(float))
    finally:
        env.close()
    # float32 actions move the point by ~1e-7 of the box; the reward is the negative cost
    assert -reward == pytest.approx(result.objective, rel=1e-4)
    again = minimize(two_link, "ng:TwoPointsDE", budget=400, seed=3)
    assert again.history == result.history  # seeded: the same run


def test_unknown_external_optimisers_are_refused_by_name():
    with pytest.raises(ValueError, match="Nevergrad has no optimiser 'NoSuchThing'"):
        optimizer_spec("ng:NoSuchThing")
    with pytest.raises(ValueError, match="ng:NAME"):
        SolveRequest(scenario="paper-two-link", optimizer={"name": "cobyla"})
    with pytest.raises(ValueError, match=r"optimizer options: ng:CMA\.batch"):
        SolveRequest(scenario="paper-two-link", optimizer={"name": "ng:CMA", "options": {"batch": 0}})


def test_time_to_feasible_is_where_the_best_plan_first_passes_the_verdict(two_link):
    colliding = minimize(two_link, "bfgs", budget=3000)  # test2's initial plan goes through an obstacle
    evaluations, seconds = colliding.first_feasible
    assert 1 < evaluations <= colliding.evaluations and 0 < seconds <= colliding.wall_time_s
    assert not two_link.judge(two_link.report(two_link.initial_x)).feasible
    # improvements came before it: the colliding start among them
    earlier = [e for e, _ in colliding.history if e < evaluations]
    assert earlier and colliding.history_seconds == sorted(colliding.history_seconds)
    data = load_scenario("paper-two-link").model_dump(mode="json", exclude_none=True) | {"obstacles": []}
    with Problem(parse_scenario(data, "open"), variant="test2") as open_field:
        assert open_field.judge(open_field.report(open_field.initial_x)).feasible
        assert minimize(open_field, "random", budget=50).first_feasible[0] == 1  # the start is feasible
