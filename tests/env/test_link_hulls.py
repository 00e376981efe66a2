"""Mesh links as fitted convex hulls: GJK and EPA against independent oracles, the fitted
hulls' cover, and the slack against PyBullet's own mesh distances.

The oracles share nothing with the kernel: a polytope pair's distance is a non-negative
least-squares problem over the two vertex sets' convex weights (scipy's NNLS), and the
penetration depth of two polytopes is the separating-axis minimum over face normals and
edge-edge cross products.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.optimize import nnls
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

from viapoint.env import CATALOGUE, Obstacle, Scene
from viapoint.env.core.distance import _hull_gap, capsule_ends
from viapoint.env.core.evaluator import (
    HULL_TOLERANCE,
    TIGHT_HULL_TOLERANCE,
    TIGHT_HULL_VERTICES,
    TrajectoryEvaluator,
)
from viapoint.env.core.hull import hull_distance
from viapoint.env.core.kinematics import frames
from viapoint.env.core.mesh_check import mesh_distances
from viapoint.env.core.separation import hull_bound
from viapoint.env.core.structures import BOX, CYLINDER, SPHERE, Model, Obstacles, new_data, new_hull_scratch
from viapoint.env.robot.capsules import HULL_PAD


def _polytope_distance(P: np.ndarray, Q: np.ndarray) -> float:
    """min |P^T l - Q^T m| over convex weights l, m: NNLS with the two sums as heavy rows."""
    heavy = 1e3
    rows = np.vstack([np.hstack([P.T, -Q.T]),
                      np.r_[heavy * np.ones(len(P)), np.zeros(len(Q))],
                      np.r_[np.zeros(len(P)), heavy * np.ones(len(Q))]])
    weights, _ = nnls(rows, np.r_[np.zeros(3), heavy, heavy], maxiter=10_000)
    return float(np.linalg.norm(P.T @ weights[:len(P)] - Q.T @ weights[len(P):]))


def _edges(hull: ConvexHull) -> set[tuple[int, int]]:
    return {tuple(sorted((s[i], s[(i + 1) % 3]))) for s in hull.simplices for i in range(3)}


def _penetration(P: np.ndarray, Q: np.ndarray) -> float:
    """The separating-axis minimum overlap of two overlapping polytopes: their penetration depth."""
    hp, hq = ConvexHull(P), ConvexHull(Q)
    axes = list(hp.equations[:, :3]) + list(hq.equations[:, :3])
    for (a, b), (c, d) in itertools.product(_edges(hp), _edges(hq)):
        n = np.cross(P[b] - P[a], Q[d] - Q[c])
        if np.linalg.norm(n) > 1e-9:
            axes.append(n / np.linalg.norm(n))
    return min(min((P @ n).max() - (Q @ n).min(), (Q @ n).max() - (P @ n).min()) for n in axes)


def _box_corners(half: np.ndarray, rotation: np.ndarray, centre: np.ndarray) -> np.ndarray:
    return np.array(list(itertools.product((-1, 1), repeat=3))) * half @ rotation.T + centre


def _cylinder_points(radius: float, half: float, rotation: np.ndarray, centre: np.ndarray,
                     sides: int = 2000) -> np.ndarray:
    angle = np.linspace(0.0, 2 * np.pi, sides, endpoint=False)
    rim = np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=1)
    local = np.vstack([np.column_stack([rim, np.full(sides, z)]) for z in (-half, half)])
    return local @ rotation.T + centre


def _distance(points, R, p, kind, size, rotation, centre) -> float:
    return hull_distance(np.ascontiguousarray(points), 0, len(points), R, p, kind, np.asarray(size, dtype=float),
                         rotation, np.asarray(centre, dtype=float), new_hull_scratch(), 1.0, 0.0, 0.0, np.inf)


def test_gjk_and_epa_equal_the_oracles_for_boxes_spheres_and_cylinders():
    """900 random hull-obstacle pairs, about half of them overlapping: boxes and sphere centres
    to 1e-7 m on both sides; cylinders apart against a 2,000-sided prism (which lies inside the
    cylinder by at most 1.2e-7 m here)."""
    rng = np.random.default_rng(5)
    errors = {"box apart": [], "box inside": [], "point apart": [], "point inside": [], "cylinder apart": []}
    for trial in range(300):
        points = rng.normal(size=(12, 3)) * [0.05, 0.08, 0.03]
        R, p = Rotation.random(random_state=trial).as_matrix(), rng.normal(size=3) * 0.02
        world = points @ R.T + p
        half, rotation = rng.uniform(0.02, 0.1, 3), Rotation.random(random_state=1000 + trial).as_matrix()
        centre = rng.normal(size=3) * 0.1
        ours = _distance(points, R, p, BOX, half, rotation, centre)
        corners = _box_corners(half, rotation, centre)
        if ours > 0:
            errors["box apart"].append(ours - _polytope_distance(world, corners))
        else:
            errors["box inside"].append(ours + _penetration(world, corners))
        facets, point = ConvexHull(world).equations, p + rng.normal(size=3) * 0.04
        depth = float((facets[:, :3] @ point + facets[:, 3]).max())  # > 0: outside
        ours = _distance(points, R, p, SPHERE, (0.0, 0.0, 0.0), np.eye(3), point)
        if depth > 0:
            errors["point apart"].append(ours - _polytope_distance(world, point[None]))
        else:
            errors["point inside"].append(ours - depth)  # inside a polytope: the nearest facet's depth
        radius, length = rng.uniform(0.02, 0.06), rng.uniform(0.04, 0.2)
        ours = _distance(points, R, p, CYLINDER, (radius, length / 2, 0.0), rotation, centre)
        if ours > 1e-3:
            prism = _cylinder_points(radius, length / 2, rotation, centre)
            errors["cylinder apart"].append(ours - _polytope_distance(world, prism))
    for name, values in errors.items():
        assert len(values) > 40, name
    for name in ("box apart", "box inside", "point apart", "point inside"):
        assert np.max(np.abs(errors[name])) < 1e-7, name
    # the prism is inside the cylinder: the cylinder is at most as far, and by no more than its sag
    assert np.max(errors["cylinder apart"]) < 1e-7
    assert np.min(errors["cylinder apart"]) > -1e-6


def test_gjk_ends_at_the_gap_between_parallel_faces():
    """A flat link face parallel to a box's face, 10 um to 1 mm apart and overlapping sideways
    (the shelf-and-gripper case where GJK's simplex goes flat): the distance is the gap, from
    any first direction.  Before GJK's stall test read the distance's own bracket, some of
    these ended 1 cm too far (a plan reported clear while 5 mm into a shelf)."""
    rng = np.random.default_rng(8)
    worst = 0.0
    for trial in range(200):
        turn = Rotation.random(random_state=trial).as_matrix()
        half, gap = rng.uniform(0.02, 0.1, 3), 10 ** rng.uniform(-5, -3)
        face = np.array(list(itertools.product((-1, 1), repeat=3))) * [0.04, 0.01, 0.05]
        grid = np.array([[x, -0.01, z] for x in np.linspace(-0.04, 0.04, 5) for z in np.linspace(-0.05, 0.05, 5)])
        points = np.vstack([face, grid])  # the link's frame: its face y = -0.01 towards the box
        shift = rng.uniform(-0.5, 0.5, 2) * [min(half[0], 0.04), min(half[2], 0.05)]
        p = np.array([shift[0], half[1] + gap + 0.01, shift[1]]) @ turn.T  # box at the origin, turned
        for guess in np.vstack([np.eye(3), -np.eye(3), rng.normal(size=(4, 3))]):
            ours = hull_distance(points, 0, len(points), turn, p, BOX, half, turn, np.zeros(3),
                                 new_hull_scratch(), *guess, np.inf)
            worst = max(worst, abs(ours - gap))
    assert worst < 1e-9


def test_a_fitted_hull_covers_every_vertex_of_the_full_hull():
    """Each Panda link as the kernels hold it: every vertex left out lies within the rounding
    radius (less the pad) of the kept ones' hull (NNLS distances), the radius is within the
    fitting tolerance, and the fingers, whose few vertices reach the tight tolerance, are fitted
    that tightly while the larger links keep the coarser fit."""
    evaluator = _evaluator(CATALOGUE["franka-panda"], ())
    fitted = {shape.capsule.link: shape for shape in evaluator.shapes if len(shape.hull)}
    assert len(fitted) >= 8
    for shape in fitted.values():
        full = shape.capsule.points[ConvexHull(shape.capsule.points).vertices]
        spread = shape.hull_radius - HULL_PAD
        assert len(shape.hull) < len(full) and spread <= HULL_TOLERANCE
        worst = max(_polytope_distance(shape.hull, v[None]) for v in full)
        assert worst <= spread + 1e-9
    fingers = [fitted[f"panda_{side}finger"] for side in ("left", "right")]
    assert all(f.hull_radius - HULL_PAD <= TIGHT_HULL_TOLERANCE and len(f.hull) <= TIGHT_HULL_VERTICES
               for f in fingers)
    assert fitted["panda_link5"].hull_radius - HULL_PAD > TIGHT_HULL_TOLERANCE  # too many vertices to be tight


def _evaluator(robot, obstacles) -> TrajectoryEvaluator:
    scene = Scene(robot, obstacles)
    try:
        return TrajectoryEvaluator(scene.robot, scene.joint_names, scene.ee_link_name, scene.ee_offset,
                                   scene.obstacles, (0.0, 0.0, -9.81), scene.actuator_inertia)
    finally:
        scene.close()


@pytest.mark.parametrize("robot_name", ["franka-panda", "kuka-iiwa"])
def test_the_hulls_are_conservative_and_tight_against_pybullet_meshes(robot_name):
    """1,200 random configurations with a sphere, a posed box and a posed cylinder near a random
    link (3,600 robot-obstacle pairs): where PyBullet's meshes are 0-20 cm apart, the kernel is
    never farther, its median slack is under 4 mm and its 95th percentile and largest under 5 mm
    (docs/problem.md: 3.5-3.7, 4.3 and 4.7 mm; issue 25 asked 5 mm and 1 cm); no contact
    is missed, and where PyBullet reports more than 2 mm of penetration, the kernel reports at
    least as much and no more than 1 cm beyond it (PyBullet's depth is EPA's too)."""
    bullet, ours = mesh_distances(robot_name, 1200, seed=11)
    apart = (bullet > 0) & (bullet < 0.2)
    slack = (bullet - ours)[apart]
    assert slack.size > 1000
    assert slack.min() >= 0.0
    assert np.median(slack) <= 4e-3 and np.percentile(slack, 95) <= 5e-3 and slack.max() <= 5e-3
    assert not np.any((bullet <= 0) & (ours > 0))
    deep = bullet < -2e-3
    assert deep.sum() > 500
    assert np.all(ours[deep] <= bullet[deep]) and np.all(ours[deep] >= bullet[deep] - 1e-2)


def test_the_mesh_check_asks_pybullet_on_the_samples_the_clearance_was_taken_on():
    """With collision oversampling the kernel takes the distances between the cost grid's
    samples too: ``mesh_clearance_m`` is PyBullet's minimum over those same instants (the
    spline sampled here at T * linspace(0, 1, (N - 1) * oversampling + 1)), not over the
    cost grid's alone, so the two clearances compare like for like."""
    from viapoint.env import JointSpline, Problem

    samples, oversampling = 12, 4
    with Problem("panda-shelf") as problem:
        x = problem.initial_x
        checked = problem.evaluate_batch(x[None], samples, oversampling, mesh_check=True)
        designed = problem.design(x[None])[0]
        times, positions = problem.layout.knots(designed, problem.start)
        instants = times[-1] * np.linspace(0.0, 1.0, (samples - 1) * oversampling + 1)
        fine = JointSpline(times, positions).sample(instants).q
        coarse = JointSpline(times, positions).sample(times[-1] * np.linspace(0.0, 1.0, samples)).q
        on_fine, on_coarse = problem.scene.distances(fine).min(), problem.scene.distances(coarse).min()
    assert on_fine < on_coarse - 1e-3  # the instants between the cost grid's samples matter here
    assert checked.metrics["mesh_clearance_m"][0] == pytest.approx(on_fine, abs=1e-12)
    assert checked.metrics["clearance_m"][0] <= on_fine + 1e-9


def test_one_clearance_from_the_cost_to_the_report_and_the_env():
    """A Panda plan among the shelf: the env's info and the cost grid report one clearance; the
    result's ``clearance_m`` is the same shapes' minimum over the dense grid, and
    ``mesh_clearance_m`` PyBullet's over the same samples, never below it."""
    import gymnasium as gym

    from viapoint.env import Problem

    environment = gym.make("viapoint/PathPlanning-v0", scenario="panda-shelf")
    try:
        _, info = environment.reset(seed=0)
        action = np.clip(info["initial_action"] + 0.05, -1.0, 1.0)
        _, _, *_, step_info = environment.step(action)
    finally:
        environment.close()
    with Problem("panda-shelf") as problem:
        x = problem.layout.decode(action)
        assert step_info["metrics"]["clearance_m"] == pytest.approx(problem.evaluate(x).metrics["clearance_m"],
                                                                    abs=1e-12)
        report = problem.report(x)
        qs = report.motion.q  # the dense grid's samples, the final configuration projected as evaluated
        still = problem.evaluator.distances(qs, problem.obstacle_centres())
        shapes, mesh = still.min(axis=1), problem.scene.distances(qs).min(axis=1)
        # refined between samples (the parabola's vertex), never above the sampled minimum (to
        # rounding: the report's kernel runs the samples in another batch)
        assert shapes.min() - 1e-3 < report.metrics["clearance_m"] <= shapes.min() + 1e-12
        assert report.metrics["mesh_clearance_m"] == pytest.approx(mesh.min(), abs=1e-12)
        assert np.all(shapes <= mesh) and report.metrics["clearance_m"] <= report.metrics["mesh_clearance_m"]


@pytest.mark.parametrize("robot_name", ["franka-panda", "kuka-iiwa"])
def test_separating_axis_bounds_never_exceed_the_hull_distance(robot_name):
    """Random configurations with a sphere, a turned box and a turned cylinder near a random
    link, about a third of the hull-obstacle pairs overlapping: the separating-axis bound is
    never above GJK's or EPA's distance; where it says it is a box's depth, it is EPA's to
    1e-7 m and so is its direction; and with the pair's last direction to start from (as
    every exact distance leaves it) it is within 2 mm of the distance on most pairs."""
    rng = np.random.default_rng(3)
    obstacles = [Obstacle("sphere", (0.0, 0.0, 0.0), radius=0.06),
                 Obstacle("box", (0.0, 0.0, 0.0), half_extents=(0.12, 0.05, 0.2),
                          orientation=tuple(Rotation.random(random_state=1).as_quat())),
                 Obstacle("cylinder", (0.0, 0.0, 0.0), radius=0.05, length=0.3,
                          orientation=tuple(Rotation.random(random_state=2).as_quat()))]
    scene = Scene(CATALOGUE[robot_name], obstacles)
    try:
        lo, hi = scene.joint_limits.T
        evaluator = TrajectoryEvaluator(scene.robot, scene.joint_names, scene.ee_link_name, scene.ee_offset,
                                        scene.obstacles, (0.0, 0.0, -9.81), scene.actuator_inertia)
    finally:
        scene.close()
    model, shapes = Model(*evaluator._model), Obstacles(*evaluator._obstacles)
    hulled = [c for c in range(len(model.capsule_link)) if model.hull_start[c + 1] > model.hull_start[c]]
    data = new_data(model, 3)
    below, exact, direction, close, pairs = [], [], [], 0, 0
    for _ in range(300):
        q = rng.uniform(lo, hi)
        link = model.capsule_link[int(rng.choice(hulled))]
        origin = evaluator.points(q[None], [int(link)], np.zeros((1, 3)))[0, 0]
        poses = evaluator.poses(origin + rng.normal(0.0, 0.08, (3, 3)))
        frames(model, data, q)
        capsule_ends(model, data)
        data.guesses[:] = 0.0
        for c in hulled:
            for k in range(3):
                cold, says_exact = hull_bound(model, shapes, poses, data, c, k)
                witness = data.hull.point[2].copy()
                gap = _hull_gap(model, shapes, poses, data, c, k, np.inf)  # leaves the pair's direction
                warm, _ = hull_bound(model, shapes, poses, data, c, k)
                below += [cold - gap, warm - gap]
                pairs += gap < 0.1
                close += gap < 0.1 and gap - warm < 2e-3
                if says_exact:
                    exact.append(cold - gap)
                    direction.append(np.linalg.norm(witness - data.hull.point[2]) if gap < -1e-4 else 0.0)
    assert max(below) <= 1e-9
    assert len(exact) > 50 and np.max(np.abs(exact)) < 1e-7 and np.max(direction) < 1e-6
    assert close > 0.6 * pairs


@pytest.mark.parametrize("scenario", ["panda-shelf", "panda-table", "panda-can", "iiwa-reach"])
def test_the_reports_mesh_check_equals_pybullets_minimum_over_every_sample(scenario):
    """The report asks PyBullet only where the shapes come near their closest approach; over
    random plans (some in collision, some clear), its minimum is PyBullet's over every sample."""
    from viapoint.env import Problem

    rng = np.random.default_rng(7)
    with Problem(scenario) as problem:
        designs = [problem.initial_x] + [problem.layout.decode(rng.uniform(-0.6, 0.6, problem.layout.size))
                                         for _ in range(3)]
        for x in designs:
            report = problem.report(x)
            everywhere = problem.scene.distances(report.motion.q).min()
            assert report.metrics["mesh_clearance_m"] == pytest.approx(everywhere, abs=1e-12)
