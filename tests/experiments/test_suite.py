"""Benchmark suites as data: 60 instances, each reproducible from (family, seed)."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from viapoint.env import load_scenario
from viapoint.experiments.suite import SuiteError, instances, load_suite


def test_the_default_suite_has_sixty_named_instances_and_a_quick_subset():
    suite = load_suite("default")
    names = [i.name for i in instances(suite, plan=False)]
    assert len(names) == len(set(names)) == 60
    assert len({i.family for i in instances(suite, plan=False)}) == 10
    assert set(suite.quick) <= set(names) and len(suite.quick) == 3


@pytest.fixture(scope="module")
def quick():
    return instances(load_suite("default"), quick=True)


def test_an_instance_is_the_same_every_time_it_is_made(quick):
    again = instances(load_suite("default"), quick=True)
    assert [i.scenario for i in again] == [i.scenario for i in quick]


def test_perturbations_stay_within_their_spread_and_keep_the_goal_reachable(quick):
    study, easy, medium = quick
    assert study.scenario == load_scenario("paper-two-link").model_dump(mode="json", exclude_none=True)
    for instance, spread in ((easy, 0.02), (medium, 0.05)):
        nominal = load_scenario(instance.scenario["name"].split("~")[0])
        goal = np.array(instance.scenario["goal"]["position"])
        assert 0 < np.max(np.abs(goal - nominal.goal.position)) <= spread
        for moved, original in zip(instance.scenario["obstacles"], nominal.obstacles, strict=True):
            offset = np.abs(np.array(moved["position"]) - original.position)
            assert 0 < offset.max() <= spread
        with instance.problem() as problem:  # plannable: the goal has an IK solution
            np.testing.assert_allclose(problem.goal, goal)
            assert problem.end_effector(problem.initial_x[-problem.dof:]) == pytest.approx(goal, abs=1e-6)


@pytest.mark.parametrize(("change", "message"), [
    ({"families": [{"name": "x", "scenarios": ["paper-two-link"], "variants": ["test9"]}]}, "not a variant"),
    ({"families": [{"name": "x", "scenarios": ["paper-two-link"], "variants": ["test1"], "seeds": 3}]},
     "need a spread"),
    ({"quick": ["nothing/at/all/0"]}, "field 'quick'"),
    ({"families": [{"name": "x", "variants": ["test1"]}]}, "name scenarios, or an mbm problem file"),
    ({"families": [{"name": "x", "mbm": "mbm/configs/problems/box_panda.yaml", "scenarios": ["paper-two-link"],
                    "variants": ["balanced"]}]}, "no scenarios or spreads"),
    ({"families": [{"name": "x", "mbm": "mbm/nothing.yaml", "variants": ["balanced"]}]}, "no such problem file"),
    ({"families": [{"name": "x", "mbm": "mbm/configs/problems/box_panda.yaml", "variants": ["test1"]}]},
     "not an imported variant"),
])
def test_bad_suites_name_the_field(tmp_path, change, message):
    data = {"name": "s", "families": [{"name": "study", "scenarios": ["paper-two-link"], "variants": ["test1"]}]}
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(data | change))
    with pytest.raises(SuiteError, match=message):
        load_suite(path)


def test_turned_families_turn_boxes_cylinders_and_the_pose_goal(tmp_path):
    """A family with rotation spreads writes each instance's turned boxes and cylinders and its
    goal orientation into the instance's scenario; the instance plans for that pose."""
    from scipy.spatial.transform import Rotation

    from viapoint.env.problem.verdict import rotation_angle

    data = {"name": "turned", "families": [{"name": "can", "scenarios": ["panda-can"], "variants": ["avoid"],
                                            "obstacle_rotation_spread": 0.1, "goal_orientation_spread": 0.05,
                                            "seeds": 2}]}
    path = tmp_path / "turned.yaml"
    path.write_text(yaml.safe_dump(data))
    made = instances(load_suite(path))
    again = instances(load_suite(path))
    assert [i.scenario for i in made] == [i.scenario for i in again] and len(made) == 2
    nominal = load_scenario("panda-can")
    for instance in made:
        for moved, original in zip(instance.scenario["obstacles"], nominal.obstacles, strict=True):
            turn = Rotation.from_quat(moved["orientation"]) * Rotation.from_quat(original.quaternion()).inv()
            assert 0 < turn.magnitude() <= np.sqrt(3) * 0.1 + 1e-9
            assert "rpy" not in moved
        goal = Rotation.from_quat(instance.scenario["goal"]["orientation"])
        turn = (Rotation.from_quat(nominal.goal.quaternion()).inv() * goal).magnitude()
        assert 0 < turn <= np.sqrt(3) * 0.05 + 1e-9
        with instance.problem() as problem:
            final = problem.initial_x[-problem.dof:]
            tool = problem.evaluator.tool_rotations(final[None])[0]
            assert rotation_angle(goal.as_matrix().T @ tool) < 1e-6
