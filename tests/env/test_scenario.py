"""Scenario files: the shipped ones load, broken ones name the field and the reason."""

from __future__ import annotations

import copy

import pytest
import yaml

from viapoint.env import ScenarioError, list_scenarios, load_scenario, parse_scenario
from viapoint.env.problem.scenario import SCENARIO_DIR


def _paper() -> dict:
    return yaml.safe_load((SCENARIO_DIR / "paper-two-link.yaml").read_text())


def test_shipped_scenarios_load():
    assert {"paper-two-link", "paper-elbow", "iiwa-reach"} <= set(list_scenarios())
    for name in list_scenarios():
        assert load_scenario(name).name == name


def test_paper_scenarios_are_as_designed():
    two_link = load_scenario("paper-two-link")
    assert two_link.gravity == (0.0, -9.81, 0.0)
    assert [o.position for o in two_link.obstacles] == [(1.75, 1.0, 0.0), (1.75, -0.5, 0.0)]
    assert two_link.reference_duration == 10.0 and two_link.samples == 50
    elbow = load_scenario("paper-elbow")
    assert elbow.robot_spec().dh[0] == (0.0, 1.57, 1.0)
    weights = {name: v.weights for name, v in elbow.variants.items()}
    assert weights["test1"] == {"obstacle": 1, "time": 1, "power": 0, "position": 1}
    assert [elbow.variants[v].via_points for v in ("test1", "test2", "test3")] == [1, 1, 2]


def _mutate(path: list, value=None, delete: bool = False) -> dict:
    data = copy.deepcopy(_paper())
    node = data
    for key in path[:-1]:
        node = node[key]
    if delete:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return data


@pytest.mark.parametrize(
    ("path", "value", "delete", "field", "reason"),
    [
        (["goal"], None, True, "goal", "Field required"),
        (["reference_duration"], -1.0, False, "reference_duration", "greater than 0"),
        (["robot"], "robby", False, "robot", "unknown robot"),
        (["obstacles", 0, "type"], "cone", False, "obstacles.0.type", "'point', 'sphere', 'box' or 'cylinder'"),
        (["obstacles", 1, "radius"], 0.3, False, "obstacles.1", "a point has no radius"),
        (["variants", "test1", "weights", "speed"], 1, False, "variants.test1.weights", "unknown criterion"),
        (["variants", "test2", "via_points"], -2, False, "variants.test2.via_points", "greater than"),
        (["start", "branch"], [0, 2], False, "start.branch.1", "Input should be"),
        (["samples"], "many", False, "samples", "valid integer"),
        (["colour"], "red", False, "colour", "Extra inputs are not permitted"),
    ],
)
def test_bad_fields_are_named(path, value, delete, field, reason):
    with pytest.raises(ScenarioError) as info:
        parse_scenario(_mutate(path, value, delete), "broken.yaml")
    message = str(info.value)
    assert f"field '{field}" in message
    assert reason in message


def test_bad_file_names_the_file_and_field(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text(yaml.safe_dump(_mutate(["gravity"], [0, 1])))
    with pytest.raises(ScenarioError, match=r"mine.yaml: field 'gravity.*Field required"):
        load_scenario(path)
    path.write_text("name: [unclosed")
    with pytest.raises(ScenarioError, match="not valid YAML"):
        load_scenario(path)


def test_inline_dh_robot_lengths_are_checked():
    data = _paper()
    data["robot"] = {"dh": [[1, 0, 0], [1, 0, 0]], "masses": [1.0], "inertia_radius": 0.1,
                     "joint_limits": [[-1, 1], [-1, 1]]}
    with pytest.raises(ScenarioError, match="masses needs 2 entries"):
        parse_scenario(data)


@pytest.mark.parametrize(
    ("robot", "duration", "message"),
    [
        ({"dh": [[1, 0, 0]], "masses": [1, 2], "inertia_radius": 0.1, "joint_limits": [[-1, 1]]}, 1.0,
         "field 'robot.dh': masses needs 1 entries"),
        (3, 1.0, "field 'robot': give a catalogue name, a DH table"),
        ({"dh": [[1e308, 0, 0]], "masses": [1], "inertia_radius": 0.1, "joint_limits": [[-1, 1]]}, 1.0,
         "field 'robot.dh.dh.0.0': Input should be less than or equal to 1000"),
        ("two-link-planar", 1e300, "field 'reference_duration': Input should be less than or equal to 3600"),
    ],
)
def test_inline_robots_and_sizes_get_plain_messages(robot, duration, message):
    """No pydantic union internals (function-after[...]) in a message; absurd sizes refused."""
    with pytest.raises(ScenarioError) as error:
        parse_scenario({"name": "x", "robot": robot, "start": {"configuration": [0.0]}, "goal": [1, 0, 0],
                        "reference_duration": duration})
    assert message in str(error.value) and "function-after" not in str(error.value)
