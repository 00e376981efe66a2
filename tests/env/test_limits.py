"""Actuator limits: from the URDF, the scenario or a variant; exact velocity checks; they set
the minimum-time motion when they bind."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from viapoint.env import Problem, ScenarioError, load_scenario, parse_scenario
from viapoint.optimizers.registry import minimize


def _urdf_limits(problem: Problem) -> dict[str, list[float]]:
    """The <limit> elements of the controlled joints, read from the URDF file PyBullet loads
    (pybullet_data's with the robot's published limits written over it)."""
    with problem.robot.urdf_file() as path:
        root = ET.parse(path).getroot()
    joints = {j.get("name"): j.find("limit") for j in root.iter("joint")}
    names = problem.scene.joint_names
    return {"torque": [float(joints[n].get("effort")) for n in names],
            "velocity": [float(joints[n].get("velocity")) for n in names]}


@pytest.mark.parametrize("name", ["iiwa-reach", "panda-shelf"])
def test_urdf_robots_take_their_limits_from_the_urdf(name):
    with Problem(name) as problem:
        expected = _urdf_limits(problem)
        np.testing.assert_array_equal(problem.actuator_limits["torque"], expected["torque"])
        np.testing.assert_array_equal(problem.actuator_limits["velocity"], expected["velocity"])


def test_dh_robots_have_limits_only_where_given():
    with Problem("paper-two-link", variant="test1") as plain:
        assert plain.actuator_limits == {"velocity": None, "torque": None}
        assert "velocity_limit_violation" not in plain.report(plain.initial_x).metrics
    with Problem("paper-two-link", variant="test1-limits") as limited:
        np.testing.assert_array_equal(limited.actuator_limits["velocity"], [0.25, 0.25])
        np.testing.assert_array_equal(limited.actuator_limits["torque"], [250.0, 80.0])


def test_a_variants_limits_need_one_value_per_joint():
    data = load_scenario("paper-two-link").model_dump(mode="json")
    data["variants"]["odd"] = {"weights": {"time": 1}, "velocity_limits": [1.0, 1.0, 1.0]}
    with pytest.raises(ScenarioError, match=r"variants\.odd\.velocity_limits: needs 2 entries"):
        Problem(parse_scenario(data), variant="odd")


@pytest.mark.parametrize("scenario", ["paper-two-link", "paper-elbow"])
def test_binding_limits_set_the_minimum_time(scenario):
    """test1 minimises time: without limits T runs to the duration bound 0.5 T_ref; with
    them the velocity limit binds and T is well above that bound, and a faster copy of the
    same path is judged a velocity-limit violation."""
    with Problem(scenario, variant="test1-limits") as problem:
        outcome = minimize(problem, "cmaes", seed=0)
        report = problem.report(outcome.x)
        verdict = problem.judge(report, problem.evaluate(outcome.x))
        limit = problem.actuator_limits["velocity"]
        peak = np.asarray(report.metrics["peak_velocity_rad_s"])
        duration = report.metrics["duration_s"]
        assert verdict.feasible, verdict.reasons
        assert duration > 1.5 * problem.layout.duration_range[0]
        assert np.max(peak / limit) == pytest.approx(1.0, abs=0.01)  # the limit binds
        faster = problem.layout.retimed(outcome.x, 0.8 * duration)
        # the same path in 80 % of the time: every speed grows by 1.25
        quick = problem.report(faster)
        np.testing.assert_allclose(quick.metrics["peak_velocity_rad_s"], peak / 0.8, rtol=1e-9)
        assert "velocity_limit" in problem.judge(quick, problem.evaluate(faster)).violations
