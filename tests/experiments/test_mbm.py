"""MotionBenchMaker problem files imported as MBM's C++ reads them, checked against PyBullet."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from viapoint.env import Problem, parse_scenario
from viapoint.experiments import mbm
from viapoint.experiments.suite import instances, load_suite, stable_seed

PROBLEMS = Path(mbm.__file__).parent / "suite" / "mbm" / "configs" / "problems"
FILES = ["bookshelf_small_panda", "box_panda", "cage_panda", "table_pick_panda"]


def _pose(position, quaternion) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = Rotation.from_quat(quaternion).as_matrix(), position
    return out


@pytest.fixture(scope="module")
def box() -> mbm.MBMProblem:
    return mbm.load_problem(PROBLEMS / "box_panda.yaml")


@pytest.mark.parametrize("name", FILES)
def test_every_vendored_family_loads_with_the_robot_files_start(name):
    problem = mbm.load_problem(PROBLEMS / f"{name}.yaml")
    assert problem.robot == "franka-panda"
    np.testing.assert_array_equal(problem.start, [0, -0.785, 0, -2.356, 0, 1.571, 0.785])  # panda.yaml's arm joints
    # panda.yaml opens the fingers 0.065 m, past the URDF's 0.04: held open at the bound
    assert problem.held == {"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04}
    assert problem.goals and problem.objects


def test_the_nominal_scene_is_moved_by_the_base_offset(box):
    still = dataclasses.replace(box, variations=())
    poses = mbm.sample_scene(still, np.random.default_rng(0))
    # scene_box.yaml's Can1 at (0.8, 0, 0.55), moved by base_offset (-0.15, 0, -1.02)
    np.testing.assert_allclose(poses["Can1"][0][:3, 3], [0.65, 0.0, -0.47], atol=1e-12)
    np.testing.assert_allclose(poses["side_cap"][0][:3, :3],
                               Rotation.from_quat([0, 0.383, 0, 0.924]).as_matrix(), atol=1e-3)


def test_the_world_variation_moves_everything_rigidly_and_an_objects_own_moves_it_alone(box):
    rng = np.random.default_rng(3)
    nominal = mbm.sample_scene(dataclasses.replace(box, variations=()), rng)
    world_only = dataclasses.replace(box, variations=tuple(v for v in box.variations if "World" in v.names))
    moved = mbm.sample_scene(world_only, rng)
    transforms = [moved[name][0] @ np.linalg.inv(nominal[name][0]) for name in nominal]
    for transform in transforms[1:]:
        np.testing.assert_allclose(transform, transforms[0], atol=1e-12)  # one rigid motion for all
    can_only = dataclasses.replace(box, variations=tuple(v for v in box.variations if "Can1" in v.names))
    shifted = mbm.sample_scene(can_only, rng)
    assert all(np.array_equal(shifted[name][0], nominal[name][0]) for name in nominal if name != "Can1")
    local = np.linalg.inv(nominal["Can1"][0]) @ shifted["Can1"][0]  # the draw, in the can's own frame
    assert abs(local[0, 3]) < 1e-12 and abs(local[2, 3]) < 1e-12 and local[1, 3] != 0  # variation (0, 0.2, 0)


def test_a_variation_labelled_uniform_draws_a_gaussian_as_mbms_code_does():
    """``if (type.compare("uniform"))`` is false on a match: MBM's "uniform" runs its gaussian branch."""
    labelled = {kind: mbm.Variation(("x",), np.array([0.1, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]), kind)
                for kind in ("uniform", "gaussian")}
    rng = np.random.default_rng(0)
    draws = {kind: np.array([mbm._draw(v, rng) for _ in range(20000)]) for kind, v in labelled.items()}
    as_uniform, as_gaussian = draws["gaussian"][:, 0, 3], draws["uniform"][:, 0, 3]
    assert np.abs(as_uniform).max() <= 0.1 and np.std(as_uniform) == pytest.approx(0.1 / np.sqrt(3), rel=0.03)
    assert np.abs(as_gaussian).max() > 0.25 and np.std(as_gaussian) == pytest.approx(0.1, rel=0.03)
    yaw = Rotation.from_matrix(draws["uniform"][:, :3, :3]).as_euler("XYZ")[:, 2]
    assert np.abs(yaw).max() <= 1.0 and np.std(yaw) == pytest.approx(1.0 / np.sqrt(3), rel=0.03)


def test_a_drawn_problem_reaches_its_query_as_mbm_accepts_it_checked_in_pybullet(box):
    """The grounded configuration, put into PyBullet: panda_link8 times MBM's ee_offset is within
    MBM's acceptance (MoveIt distance 0.05) of the query pose and equal to the scenario's goal; the
    scene is clear of it; the scenario plans from MBM's start."""
    family = "test-box"
    scenarios, draws = mbm.draw_scenarios(box, 1, family)
    summary = draws.summary()
    assert summary["valid"] == 1 and summary["drawn"] == 1 + sum(summary["skipped"].values())
    scenario = scenarios[0]
    index = int(scenario["name"].rsplit("-", 1)[1])
    _, target = mbm.scenario_of(box, np.random.default_rng([index, stable_seed(family)]), "again")
    ee_offset = _pose([0, 0, -0.08], [-0.653, -0.271, -0.653, 0.271])  # box_panda.yaml's
    q = np.asarray(scenario["goal"]["ik_seed"])
    with Problem(parse_scenario(scenario, "drawn"), variant="avoid") as problem:
        scene = problem.scene
        scene.set_configuration(q)
        names = [scene.client.getJointInfo(scene.body, j)[12].decode() for j in range(scene.client.getNumJoints(
            scene.body))]
        state = scene.client.getLinkState(scene.body, names.index("panda_link8"), computeForwardKinematics=True)
        tool = _pose(state[4], state[5]) @ ee_offset
        # MoveIt's constraint distance: position weight 1, orientation 1/2 (robowflex's IKQuery),
        # Euler X-Y-Z angles folded into [0, pi/2]
        angles = np.abs(Rotation.from_matrix(target[:3, :3].T @ tool[:3, :3]).as_euler("XYZ"))
        folded = np.minimum(angles, np.pi - angles)
        assert np.linalg.norm(tool[:3, 3] - target[:3, 3]) + 0.5 * folded.sum() <= 0.05
        np.testing.assert_allclose(tool[:3, 3], scenario["goal"]["position"], atol=1e-9)
        np.testing.assert_allclose(tool[:3, :3], Rotation.from_quat(scenario["goal"]["orientation"]).as_matrix(),
                                   atol=1e-9)
        assert scene.distances(q[None]).min() >= 0
        np.testing.assert_array_equal(problem.start, box.start)


def test_skipped_draws_are_counted_with_their_reason(box):
    out_of_reach = dataclasses.replace(box, base_offset=box.base_offset @ _pose([3.0, 0, 0], [0, 0, 0, 1]))
    with pytest.raises(mbm.MBMError, match=r"0 valid problems in 3 draws .*'goal unreachable': 3"):
        mbm.draw_scenarios(out_of_reach, 1, "test-far", most_draws=3)


@pytest.mark.parametrize(("edit", "message"), [
    (lambda text: text.replace("type: cylinder", "type: cone"), r"primitives\[0\]: a box"),
    (lambda text: text.replace("dimensions: [0.14, 0.03]", "dimensions: [0.14]"), r"primitives\[0\]: a box"),
    (lambda text: text.replace("primitives:", "meshes: [a]\n      primitives:", 1), "only primitive objects"),
])
def test_a_scene_outside_the_importers_reach_is_refused_naming_the_field(tmp_path, edit, message):
    tree = tmp_path / "mbm"
    source = PROBLEMS.parents[1]
    for path in source.rglob("*.yaml"):
        target = tree / path.relative_to(source)
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(path.read_text())
    scene = tree / "configs" / "scenes" / "box" / "scene_box.yaml"
    scene.write_text(edit(scene.read_text()))
    with pytest.raises(mbm.MBMError, match=message):
        mbm.load_problem(tree / "configs" / "problems" / "box_panda.yaml")


def test_a_problem_file_outside_a_tree_or_without_a_field_is_refused(tmp_path):
    loose = tmp_path / "box.yaml"
    loose.write_text((PROBLEMS / "box_panda.yaml").read_text())
    with pytest.raises(mbm.MBMError, match="not inside a MotionBenchMaker tree"):
        mbm.load_problem(loose)
    tree = tmp_path / "mbm" / "configs" / "problems"
    tree.mkdir(parents=True)
    (tree / "box.yaml").write_text("\n".join(line for line in (PROBLEMS / "box_panda.yaml").read_text().splitlines()
                                            if not line.startswith("queries")))
    with pytest.raises(mbm.MBMError, match=r"box\.yaml: field 'queries' is missing"):
        mbm.load_problem(tree / "box.yaml")


def test_the_mbm_suite_names_its_hundred_problems_and_a_quick_four():
    suite = load_suite("mbm")
    named = instances(suite, plan=False)
    assert len(named) == 100 and {i.family for i in named} == {"mbm-bookshelf", "mbm-box", "mbm-cage",
                                                               "mbm-table-pick"}
    assert [i.name for i in instances(suite, quick=True, plan=False)] == suite.quick


def test_the_kept_draws_are_the_vendored_families_as_the_importer_draws_them_now():
    """The draws kept in mbm/drawn/ must be this importer's of these files: a changed importer or
    MBM file makes them stale (instances(load_suite("mbm")) then draws the families again)."""
    for family in load_suite("mbm").families:
        kept = json.loads((mbm.DRAWN / f"{family.name}.json").read_text())
        assert kept["digest"] == mbm.load_problem(family.mbm_path).digest, f"{family.name}: stale draws"
        assert len(kept["scenarios"]) >= family.seeds
        assert kept["draws"]["valid"] == len(kept["scenarios"])
        assert sum(kept["draws"]["skipped"].values()) == kept["draws"]["drawn"] - kept["draws"]["valid"]


def test_a_family_is_drawn_once_and_again_only_when_its_files_change(tmp_path, monkeypatch):
    family = mbm.load_problem(PROBLEMS / "table_pick_panda.yaml")  # the family quickest to draw
    first = mbm.drawn_scenarios(family, 2, "test-family", tmp_path)
    assert len(first) == 2 and (tmp_path / "test-family.json").is_file()

    def no_drawing(*args, **kwargs):
        raise AssertionError("drew again")

    monkeypatch.setattr(mbm, "draw_scenarios", no_drawing)
    assert mbm.drawn_scenarios(family, 1, "test-family", tmp_path) == first[:1]  # kept: not drawn again
    with pytest.raises(AssertionError, match="drew again"):  # more than were kept
        mbm.drawn_scenarios(family, 3, "test-family", tmp_path)
    with pytest.raises(AssertionError, match="drew again"):  # another importer or file
        mbm.drawn_scenarios(dataclasses.replace(family, digest="other"), 2, "test-family", tmp_path)
    monkeypatch.undo()
    (tmp_path / "test-family.json").unlink()
    assert mbm.drawn_scenarios(family, 2, "test-family", tmp_path) == first  # drawn again: the same draws
