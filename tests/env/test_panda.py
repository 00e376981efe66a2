"""The Franka Panda scenarios: as described, solvable, and their plans executable."""

from __future__ import annotations

import numpy as np
import pytest

from viapoint.env import Problem
from viapoint.env.motion.retime import limit_use, retime_plan
from viapoint.env.motion.simulate import simulate
from viapoint.optimizers.registry import minimize


@pytest.mark.parametrize("name", ["panda-shelf", "panda-table"])
def test_the_straight_motion_collides_but_start_and_goal_are_clear(name):
    with Problem(name) as problem:
        assert problem.report(problem.initial_x).metrics["collision"]
        ends = np.vstack([problem.start, problem.initial_x[-problem.dof:]])
        assert np.all(problem.scene.distances(ends) > 0.05)
        assert problem.end_effector(problem.initial_x[-problem.dof:]) == pytest.approx(problem.goal, abs=1e-6)


@pytest.mark.parametrize("name", ["panda-shelf", "panda-table"])
def test_a_panda_plan_is_feasible_executable_and_retimed(name):
    with Problem(name, variant="avoid") as problem:
        x = minimize(problem, "cmaes", seed=0).x
        report = problem.report(x)
        assert problem.judge(report, problem.evaluate(x)).feasible
        run = simulate(problem, x).summary()["feed_forward_and_pd"]
        assert max(run["max_error_rad"]) < 1e-3 and run["first_contact_s"] is None and not run["saturated"]
        retiming = retime_plan(problem, x)
        assert retiming.duration_s <= report.metrics["duration_s"] * (1 + 1e-3)
        use = limit_use(problem, retiming)
        assert max(max(use["velocity"]), max(use["torque"])) >= 0.99  # a limit binds
