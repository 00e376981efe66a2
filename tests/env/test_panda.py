"""The Franka Panda scenarios: as described, solvable, and their plans executable."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from viapoint.env import Problem
from viapoint.env.motion.retime import limit_use, retime_plan
from viapoint.env.motion.simulate import simulate
from viapoint.env.problem.verdict import rotation_angle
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
        assert max(max(use[q]) for q in ("velocity", "acceleration", "torque")) >= 0.99  # a limit binds
        # the datasheet's limits kept on the check's instants, PyBullet's torques among them
        _, q, qd, qdd = retiming.sample()
        torque = problem.scene.inverse_dynamics(q, qd, qdd)
        for name, value in (("velocity", qd), ("acceleration", qdd), ("torque", torque)):
            assert np.max(np.abs(value) / problem.actuator_limits[name]) <= 1 + 1e-6, name


def test_the_can_is_taken_level_from_a_turned_shelf_between_cans():
    """panda-can: a shelf of five boxes turned 35 degrees, three cans (cylinders), a pose goal
    whose approach axis is level and points into the shelf; the initial plan reaches the pose,
    clear of everything at its ends, but its straight motion collides."""
    with Problem("panda-can") as problem:
        obstacles = problem.scene.obstacles
        assert [o.kind for o in obstacles].count("cylinder") == 3
        turns = [Rotation.from_quat(o.orientation).as_rotvec() for o in obstacles if o.kind == "box"]
        assert len(turns) == 5 and all(np.allclose(t, [0.0, 0.0, np.deg2rad(35.0)], atol=1e-6) for t in turns)
        approach = problem.goal_rotation[:, 2]
        assert abs(approach[2]) < 1e-4  # level
        into = np.array([np.cos(np.deg2rad(35.0)), np.sin(np.deg2rad(35.0)), 0.0])
        assert approach @ into > 1 - 1e-4
        final = problem.initial_x[-problem.dof:]
        tool = problem.evaluator.tool_rotations(final[None])[0]
        assert rotation_angle(problem.goal_rotation.T @ tool) < 1e-6
        assert problem.end_effector(final) == pytest.approx(problem.goal, abs=1e-6)
        ends = np.vstack([problem.start, final])
        assert np.all(problem.scene.distances(ends) > 0.01)
        report = problem.report(problem.initial_x)
        assert report.metrics["collision"] and report.metrics["mesh_clearance_m"] < 0


@pytest.mark.slow
def test_a_can_plan_is_feasible_and_ends_on_the_grasp():
    with Problem("panda-can", variant="avoid") as problem:
        x = minimize(problem, "cmaes", seed=0).x
        report = problem.report(x)
        verdict = problem.judge(report, problem.evaluate(x))
        assert verdict.feasible, verdict.violations
        assert report.metrics["mesh_clearance_m"] > 0
        assert report.metrics["ee_orientation_error_rad"] < 1e-6
