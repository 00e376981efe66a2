"""The compiled hot path held against PyBullet and against independent formulas."""

from __future__ import annotations

import numpy as np
import pytest

from viapoint.env import CATALOGUE, DHRobot, Obstacle, Problem, Scene
from viapoint.env.core.evaluator import TrajectoryEvaluator
from viapoint.env.robot.kinematics import dh_frames

ROBOTS = sorted(CATALOGUE)
MESH_ROBOTS = [name for name in ROBOTS if not isinstance(CATALOGUE[name], DHRobot)]


def _evaluator(scene: Scene, gravity=(0.0, 0.0, -9.81)) -> TrajectoryEvaluator:
    return TrajectoryEvaluator(scene.robot, scene.joint_names, scene.ee_link_name, scene.ee_offset,
                               scene.obstacles, gravity, scene.actuator_inertia, friction=scene.friction)


def _random_splines(scene: Scene, rng: np.random.Generator, count: int, knots: int = 4):
    lo, hi = scene.joint_limits.T
    times = np.sort(rng.uniform(0.2, 3.0, (count, knots)), axis=1)
    times[:, 0] = 0.0
    return times, rng.uniform(lo, hi, (count, knots, scene.dof))


def _centres(scene: Scene, count: int) -> np.ndarray:
    return np.broadcast_to(np.array([o.position for o in scene.obstacles]).reshape(-1, 3),
                           (count, len(scene.obstacles), 3))


def _study_splines(problem: Problem, seed: int, count: int):
    """Knots of the initial design and ``count`` random designs, with the obstacles' centres."""
    rng = np.random.default_rng(seed)
    Z = np.vstack([problem.layout.encode(problem.initial_x), rng.uniform(-1, 1, (count, problem.layout.size))])
    times, positions = problem.layout.knots_batch(problem.layout.decode(Z), problem.start)
    return times, positions, _centres(problem.scene, len(Z))


@pytest.mark.parametrize("name", ROBOTS)
def test_torques_are_pybullets_inverse_dynamics(name):
    """Kernel (and numpy model) torques on spline samples equal calculateInverseDynamics to 1e-9."""
    gravity = (0.4, -9.81, 1.2)  # not along an axis, so every term of the gravity load shows
    scene = Scene(CATALOGUE[name], (), gravity)
    try:
        evaluator = _evaluator(scene, gravity)
        times, positions = _random_splines(scene, np.random.default_rng(3), 5)
        raw = evaluator.run(times, positions, 30, 1, _centres(scene, 5))
        for b in range(5):
            reference = scene.inverse_dynamics(raw.q[b], raw.qd[b], raw.qdd[b])
            scale = np.abs(reference).max()
            np.testing.assert_allclose(raw.torque[b], reference, rtol=0, atol=1e-9 * scale)
            numpy_model = evaluator.model.inverse_dynamics(raw.q[b], raw.qd[b], raw.qdd[b], np.array(gravity))
            np.testing.assert_allclose(numpy_model, reference, rtol=0, atol=1e-9 * scale)
    finally:
        scene.close()


@pytest.mark.parametrize("name", ROBOTS)
def test_link_frames_are_pybullets(name):
    """Link origins agree with PyBullet's link states (single precision there)."""
    scene = Scene(CATALOGUE[name])
    try:
        evaluator = _evaluator(scene)
        links = evaluator.model.links
        rng = np.random.default_rng(5)
        lo, hi = scene.joint_limits.T
        names = {scene.client.getJointInfo(scene.body, j)[12].decode(): j for j in range(
            scene.client.getNumJoints(scene.body))}
        for q in rng.uniform(lo, hi, (8, scene.dof)):
            ours = evaluator.points(q, range(len(links)), np.zeros((len(links), 3)))[0]
            scene.set_configuration(q)
            for k, link in enumerate(links):
                state = scene.client.getLinkState(scene.body, names[link.name], computeForwardKinematics=True)
                np.testing.assert_allclose(ours[k], state[4], atol=1e-6)
            if isinstance(scene.robot, DHRobot):  # and the DH product exactly
                np.testing.assert_allclose(evaluator.end_effector(q)[0], dh_frames(scene.robot.dh, q)[-1, :3, 3],
                                           atol=1e-12)
    finally:
        scene.close()


@pytest.mark.parametrize("name", ["two-link-planar", "elbow-3r"])
def test_dh_sphere_distances_are_pybullets(name):
    rng = np.random.default_rng(8)
    obstacles = [Obstacle("point", tuple(rng.uniform(-1.5, 1.5, 3))) for _ in range(3)]
    obstacles += [Obstacle("sphere", tuple(rng.uniform(-1.5, 1.5, 3)), radius=0.2)]
    scene = Scene(CATALOGUE[name], obstacles)
    try:
        evaluator = _evaluator(scene)
        times, positions = _random_splines(scene, rng, 4)
        raw = evaluator.run(times, positions, 40, 1, _centres(scene, 4))
        for b in range(4):
            np.testing.assert_allclose(raw.distances[b], scene.distances(raw.q[b]), atol=1e-6)
    finally:
        scene.close()


def _brute_box_distance(ends: np.ndarray, radius: float, centre, half) -> float:
    """Signed distance of a capsule to a box by sampling its axis densely (independent of the kernel)."""
    s = np.linspace(0.0, 1.0, 200001)[:, None]
    points = ends[0] + s * (ends[1] - ends[0])
    q = np.abs(points - centre) - half
    signed = np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
    return float(signed.min()) - radius


def test_box_distances_are_exact_and_agree_with_pybullet():
    """Capsule-to-box distances equal dense sampling of the axis (1e-6 m) and PyBullet's GJK
    (which is accurate to about 1e-3 m for capsules and boxes)."""
    box = Obstacle("box", (0.3, -0.4, 0.5), half_extents=(0.1, 0.15, 0.2))
    robot = CATALOGUE["elbow-3r"]
    scene = Scene(robot, [box])
    try:
        evaluator = _evaluator(scene)
        rng = np.random.default_rng(12)
        times, positions = _random_splines(scene, rng, 3)
        raw = evaluator.run(times, positions, 30, 1, _centres(scene, 3))
        for q, ours in zip(raw.q.reshape(-1, 3)[::7], raw.distances.reshape(-1)[::7], strict=True):
            origins = dh_frames(robot.dh, q)[:, :3, 3]
            brute = min(_brute_box_distance(origins[i : i + 2], robot.collision_radius, box.position,
                                            box.half_extents) for i in range(3))
            assert ours == pytest.approx(brute, abs=1e-6)
            bullet = scene.distances(q)[0, 0]
            if bullet > 0:  # penetration depths differ by definition; gaps must agree
                assert ours == pytest.approx(bullet, abs=1.5e-3)
    finally:
        scene.close()


@pytest.mark.parametrize("name", MESH_ROBOTS)
def test_mesh_robot_shapes_are_conservative(name):
    """For mesh links the fitted hulls hold the collision hull: their distance is never larger,
    and not smaller by more than the fitting's rounding (3 mm) and the margin pad (2 mm)."""
    obstacles = [Obstacle("sphere", (0.5, 0.3, 0.6), radius=0.1), Obstacle("point", (0.6, 0.2, 0.3)),
                 Obstacle("box", (0.3, -0.4, 0.5), half_extents=(0.1, 0.15, 0.2))]
    scene = Scene(CATALOGUE[name], obstacles)
    try:
        evaluator = _evaluator(scene)
        assert not evaluator.exact
        rng = np.random.default_rng(2)
        lo, hi = scene.joint_limits.T
        qs = rng.uniform(lo, hi, (400, scene.dof))
        ours, mesh = evaluator.distances(qs, _centres(scene, 400)), scene.distances(qs)
        apart = mesh > 0
        assert np.all(ours[apart] <= mesh[apart])
        assert np.all(ours[~apart] < 0)  # every collision of the mesh is one of the hulls'
        gaps = (mesh - ours)[apart]
        assert 0 < np.median(gaps) < 0.005  # conservative, not uselessly so
    finally:
        scene.close()


@pytest.mark.parametrize("scenario", ["paper-elbow", "iiwa-reach",
                                      pytest.param("panda-can", marks=pytest.mark.slow)])  # 16 s of exact rows
def test_pruned_fine_grid_equals_the_full_one(scenario):
    """Skipping fine samples that cannot hold a closer approach, and the fitted hulls' exact
    distance where the capsules' bound is not below the closest found, changes neither the
    minimum nor its neighbours: f1 and the clearance equal those of every fine row computed
    exactly (bit for bit with capsules; to rounding with hulls, whose GJK starts from the last
    row's direction and so takes another path when rows are skipped); every other value is a
    lower bound of the exact one."""
    from viapoint.env.problem.criteria import refined_minimum

    with Problem(scenario) as problem:
        times, positions, centres = _study_splines(problem, seed=4, count=6)
        k = problem.scenario.collision_oversampling
        pruned = problem.evaluator.run(times, positions, 50, k, centres).distances
        motion = problem.evaluator.run(times, positions, 49 * k + 1, 1, centres).q  # every fine row
        full = np.array([problem.evaluator.distances(q, centres[0]) for q in motion])
        assert np.isinf(pruned).any()  # something was skipped
        computed = np.isfinite(pruned)
        rounding = 0.0 if problem.evaluator.exact else 1e-15
        assert np.all(pruned[computed] <= full[computed] + rounding)
        if problem.evaluator.exact:
            np.testing.assert_array_equal(pruned[computed], full[computed])
        else:  # most rows hold only the capsules' bound
            assert np.mean(pruned[computed] < full[computed] - 1e-9) > 0.5
        np.testing.assert_allclose(pruned.min(axis=1), full.min(axis=1), rtol=0, atol=rounding)
        np.testing.assert_allclose(refined_minimum(pruned), refined_minimum(full), rtol=0, atol=10 * rounding)


def test_the_capsule_bounds_by_branch_and_bound_are_every_capsules_to_the_bit():
    """``distance.lower_bounds`` visits capsules by their balls' bounds and stops early; each
    obstacle's bound and its exactness equal visiting every capsule (``_capsule_bounds``), on a
    Panda among a sphere, boxes and a cylinder, turned, near and far, at random configurations."""
    from numba import njit

    from viapoint.env.core.distance import _capsule_bounds, capsule_ends, lower_bounds
    from viapoint.env.core.kinematics import frames
    from viapoint.env.core.structures import Model, Obstacles, new_data

    @njit
    def both(model, obstacles, poses, qs):
        model, obstacles = Model(*model), Obstacles(*obstacles)
        count = obstacles.kind.shape[0]
        data = new_data(model, count)
        fast, slow = np.empty((qs.shape[0], count)), np.empty((qs.shape[0], count))
        fast_exact, slow_exact = np.zeros((qs.shape[0], count), np.bool_), np.zeros((qs.shape[0], count), np.bool_)
        for r in range(qs.shape[0]):
            frames(model, data, qs[r])
            lower_bounds(model, obstacles, poses, data, fast[r], fast_exact[r])
            capsule_ends(model, data)
            for k in range(count):
                best, _ = _capsule_bounds(model, obstacles, poses, data, k)
                bound = best
                for c in range(data.gaps.shape[0]):
                    bound = min(bound, data.gaps[c])
                slow[r, k], slow_exact[r, k] = bound, best <= bound
        return fast, slow, fast_exact, slow_exact

    obstacles = (Obstacle("sphere", (0.45, 0.1, 0.5), radius=0.08),
                 Obstacle("box", (0.5, -0.3, 0.3), half_extents=(0.05, 0.2, 0.1), orientation=(0.2, 0.1, 0.3, 0.9)),
                 Obstacle("box", (0.0, 0.0, -0.05), half_extents=(1.0, 1.0, 0.05)),
                 Obstacle("cylinder", (0.3, 0.4, 0.4), radius=0.04, length=0.3, orientation=(0.5, 0.0, 0.0, 0.85)),
                 Obstacle("box", (2.0, 2.0, 2.0), half_extents=(0.1, 0.1, 0.1)))
    scene = Scene(CATALOGUE["franka-panda"], obstacles)
    try:
        evaluator = _evaluator(scene)
        lo, hi = scene.joint_limits.T
        qs = np.random.default_rng(14).uniform(lo, hi, (400, scene.dof))
        centres = np.array([o.position for o in obstacles])
        fast, slow, fast_exact, slow_exact = both(evaluator._model, evaluator._obstacles, evaluator.poses(centres), qs)
        np.testing.assert_array_equal(fast, slow)
        np.testing.assert_array_equal(fast_exact, slow_exact)
        assert (fast < 0).any() and (fast > 0.3).any()  # in contact and far, both seen
    finally:
        scene.close()


@pytest.mark.parametrize("scenario", ["paper-two-link", "iiwa-reach"])
def test_refined_clearance_is_the_dense_grids_minimum(scenario):
    """Refining the collision grid ten times over gives exactly the minimum of the whole
    finer grid, computing only a fraction of its rows."""
    with Problem(scenario) as problem:
        times, positions, centres = _study_splines(problem, seed=8, count=8)
        k = problem.scenario.collision_oversampling
        coarse = problem.evaluator.run(times, positions, 50, k, centres)
        refined = problem.evaluator.refine_clearance(coarse, times, positions, 10, centres)
        full = problem.evaluator.run(times, positions, 49 * k * 10 + 1, 1, centres).distances
        rounding = 0.0 if problem.evaluator.exact else 1e-15  # GJK's path depends on where it starts
        np.testing.assert_allclose(refined, full.min(axis=1), rtol=0, atol=rounding)
        # what the verdict asks: below 0 exact, otherwise only "not below 0"
        signed = problem.evaluator.refine_clearance(coarse, times, positions, 10, centres, below=0.0)
        lowest = full.min(axis=1)
        assert (lowest < 0).any() and (lowest >= 0).any()
        np.testing.assert_array_equal(signed < 0, lowest < 0)
        np.testing.assert_allclose(signed[lowest < 0], lowest[lowest < 0], rtol=0, atol=rounding)
        assert np.all(signed >= lowest - rounding)


def test_batch_equals_one_by_one(elbow):
    rng = np.random.default_rng(6)
    Z = rng.uniform(-1, 1, (9, elbow.layout.size))
    batch = elbow.evaluate_batch_normalized(Z)
    for i, z in enumerate(Z):
        single = elbow.evaluate_normalized(z)
        assert batch.objective[i] == pytest.approx(single.objective, rel=1e-13)
        assert batch.item(i).metrics["energy_J"] == pytest.approx(single.metrics["energy_J"], rel=1e-13)


def test_a_batchs_metrics_are_formed_when_first_read_and_are_those_of_each_row(elbow, monkeypatch):
    """Scoring forms no metric (an optimiser scores thousands of candidates and reads a few's);
    reading one forms them all once, for every row as evaluated one by one, and a pickled copy
    is a plain dict."""
    import pickle

    formed = []
    metrics = Problem._metrics
    monkeypatch.setattr(Problem, "_metrics", lambda self, *a: formed.append(1) or metrics(self, *a))
    Z = np.random.default_rng(7).uniform(-1, 1, (4, elbow.layout.size))
    batch = elbow.evaluate_batch_normalized(Z)
    assert np.all(np.isfinite(batch.objective)) and not formed
    energy = batch.metrics["energy_J"]
    assert len(formed) == 1 and set(batch.metrics) >= {"energy_J", "clearance_m", "f3_lower_bound"}
    for i, z in enumerate(Z):
        assert energy[i] == pytest.approx(elbow.evaluate_normalized(z).metrics["energy_J"], rel=1e-13)
    copy = pickle.loads(pickle.dumps(batch.metrics))
    assert type(copy) is dict and copy.keys() == batch.metrics.keys() and len(formed) == 5


def test_a_batch_split_among_threads_is_the_batch_run_on_one(iiwa, monkeypatch):
    """The kernel threads (``core.threads``) change no bit: rows, their order, every field."""
    from viapoint.env.core import evaluator as evaluator_module
    from viapoint.env.core.threads import set_kernel_threads

    rng = np.random.default_rng(11)
    Z = np.vstack([iiwa.layout.encode(iiwa.initial_x), rng.uniform(-1, 1, (10, iiwa.layout.size))])
    times, positions = iiwa.layout.knots_batch(iiwa.layout.decode(Z), iiwa.start)
    centres = _centres(iiwa.scene, len(Z))
    calls = []
    kernel = evaluator_module.evaluate_trajectories
    monkeypatch.setattr(evaluator_module, "evaluate_trajectories",
                        lambda *args: calls.append(len(args[3][0])) or kernel(*args))
    try:
        set_kernel_threads(1)
        alone = iiwa.evaluator.run(times, positions, 40, 4, centres)
        set_kernel_threads(3)
        split = iiwa.evaluator.run(times, positions, 40, 4, centres)
    finally:
        set_kernel_threads(None)
    assert calls[0] == 11 and sorted(calls[1:]) == [3, 4, 4]  # one call, then three parts
    for name, value in vars(alone).items():
        np.testing.assert_array_equal(getattr(split, name), value, err_msg=name)


def test_a_cost_that_prices_the_obstacles_at_nothing_skips_them_and_keeps_every_bit(iiwa):
    """The obstacle-free stage's evaluations compute no distance, and its cost and gradient are
    the ones with the distances computed, to the bit; a cost that prices the obstacles refuses."""
    rng = np.random.default_rng(12)
    Z = np.vstack([iiwa.layout.encode(iiwa.initial_x), rng.uniform(-1, 1, (6, iiwa.layout.size))])
    free = {**iiwa.weights, "obstacle": 0.0}
    measured = iiwa.evaluate_batch_normalized(Z, weights=free)
    skipped = iiwa.evaluate_batch_normalized(Z, weights=free, measure_obstacles=False)
    assert measured.raw.distances.shape[-1] == len(iiwa.scene.obstacles) > 0
    assert skipped.raw.distances.shape[-1] == 0
    assert np.isfinite(measured.metrics["clearance_m"]).all() and not np.isfinite(skipped.metrics["clearance_m"]).any()
    np.testing.assert_array_equal(skipped.objective, measured.objective)
    for name in ("q", "qd", "qdd", "torque", "end_effector"):
        np.testing.assert_array_equal(getattr(skipped.raw, name), getattr(measured.raw, name), err_msg=name)
    for row in range(len(Z)):
        np.testing.assert_array_equal(iiwa.gradient_at_normalized(skipped.take([row]), Z[row], weights=free),
                                      iiwa.gradient_at_normalized(measured.take([row]), Z[row], weights=free))
    with pytest.raises(ValueError, match="measure_obstacles"):
        iiwa.evaluate_batch_normalized(Z, measure_obstacles=False)


def test_each_obstacles_clearance_gradient_is_its_central_difference(iiwa):
    """The adjoint of one obstacle's clearance (its refined minimum distance, through the on-goal
    projection and the box encoding) against central differences of the evaluated clearances."""
    rng = np.random.default_rng(13)
    z = np.clip(iiwa.layout.encode(iiwa.initial_x) + 0.1 * rng.standard_normal(iiwa.layout.size), -0.9, 0.9)
    batch = iiwa.evaluate_batch_normalized(z[None], clip=False)
    clearances = iiwa.obstacle_clearances(batch)[0]
    assert clearances.min() <= batch.metrics["clearance_m"][0]  # a refined minimum is never above the samples'
    nearest = list(np.argsort(clearances)[:3])
    gradients = iiwa.clearance_gradients_normalized(batch, z, nearest)
    step = 1e-6
    for j in range(z.size):
        shift = step * np.eye(z.size)[j]
        ahead, behind = (iiwa.obstacle_clearances(iiwa.evaluate_batch_normalized((z + d)[None], clip=False))[0]
                         for d in (shift, -shift))
        np.testing.assert_allclose(gradients[:, j], ((ahead - behind) / (2 * step))[nearest], rtol=1e-4, atol=1e-7,
                                   err_msg=f"variable {j}")


def test_invalid_rows_score_infeasible_without_spoiling_the_batch(two_link):
    from viapoint.env import INFEASIBLE_COST

    Z = np.zeros((3, two_link.layout.size))
    Z[1, 0] = np.nan
    batch = two_link.evaluate_batch_normalized(Z)
    assert batch.objective[1] == INFEASIBLE_COST and not batch.valid[1]
    assert batch.objective[0] == batch.objective[2] < INFEASIBLE_COST


def test_goal_projection_lands_on_the_goal_and_keeps_what_is_there(iiwa):
    rng = np.random.default_rng(2)
    start = iiwa.initial_x[-iiwa.dof :] + 0.1 * rng.normal(size=(5, iiwa.dof))
    projected = iiwa.evaluator.project_on_goal(start, iiwa.goal, iiwa.limits)
    np.testing.assert_allclose(iiwa.evaluator.end_effector(projected), np.tile(iiwa.goal, (5, 1)), atol=1e-12)
    again = iiwa.evaluator.project_on_goal(projected, iiwa.goal, iiwa.limits)
    np.testing.assert_array_equal(again, projected)  # already on the set: unchanged
    assert np.all(np.linalg.norm(projected - start, axis=1) < 0.5)  # a nearby point of the set


@pytest.mark.parametrize("pose", [False, True], ids=["position", "pose"])
def test_goal_projection_pressed_on_a_joint_limit_moves_the_other_joints_and_settles(pose):
    """Goals reached with one joint on its limit (forward kinematics of such configurations),
    projected from starts that press that joint on it: the projection ends on the goal with the
    limit held, and projecting its result again changes nothing (the result is what is judged:
    ``Problem.report`` projects its design again)."""
    with Problem("panda-can", variant="balanced") as panda:
        rng = np.random.default_rng(4)
        limits, evaluator, joint = panda.limits, panda.evaluator, 1
        inside = limits[:, 0] + (limits[:, 1] - limits[:, 0]) * rng.uniform(0.3, 0.7, (12, panda.dof))
        inside[:, joint] = limits[joint, 1]
        goals = evaluator.end_effector(inside)
        starts = np.clip(inside + 0.15 * rng.normal(size=inside.shape), limits[:, 0], limits[:, 1])
        starts[:, joint] = limits[joint, 1]
        if pose:
            rotations = evaluator.tool_rotations(inside)
            project = [lambda q, r=r: evaluator.project_on_pose(q, goals[r], rotations[r], limits) for r in range(12)]
        else:
            project = [lambda q, r=r: evaluator.project_on_goal(q, goals[r], limits) for r in range(12)]
        for r in range(12):
            projected = project[r](starts[r][None])
            assert np.all(projected >= limits[:, 0]) and np.all(projected <= limits[:, 1])
            np.testing.assert_allclose(evaluator.end_effector(projected)[0], goals[r], atol=1e-9)
            np.testing.assert_allclose(project[r](projected), projected, atol=1e-12)


def test_compiled_reductions_equal_the_numpy_references():
    """The kernel's refined minima and exact joint ranges against criteria.refined_minimum and
    spline.position_range / peak_speed (the readable references)."""
    from viapoint.env.core.reductions import summarize
    from viapoint.env.core.spline import spline_coefficients
    from viapoint.env.core.structures import Splines
    from viapoint.env.problem.criteria import refined_minimum
    from viapoint.env.problem.spline import peak_speed, position_range

    rng = np.random.default_rng(9)
    times = np.sort(rng.uniform(0.1, 4.0, (6, 4)), axis=1)
    times[:, 0] = 0.0
    positions = rng.uniform(-2, 2, (6, 4, 3))
    coefficients = spline_coefficients(times, positions)
    distances = rng.uniform(-0.1, 1.0, (6, 40, 2))
    t = np.tile(np.linspace(0, 1, 5), (6, 1))
    zeros = np.zeros((6, 5, 3))
    summary = summarize(Splines(times, positions, coefficients), t, zeros, zeros, distances)
    clearances, lowest, highest, top_speed = summary.clearances, summary.lowest, summary.highest, summary.top_speed
    np.testing.assert_allclose(clearances, refined_minimum(distances), atol=1e-15)
    reference_low, reference_high = position_range(coefficients, np.diff(times, axis=1), positions)
    np.testing.assert_allclose(lowest, reference_low, atol=1e-12)
    np.testing.assert_allclose(highest, reference_high, atol=1e-12)
    np.testing.assert_allclose(top_speed, peak_speed(coefficients, np.diff(times, axis=1)), atol=1e-12)


def test_compiled_samples_are_the_clamped_spline(elbow):
    """q, qd, qdd on the cost grid equal JointSpline (itself checked against scipy's CubicSpline)."""
    from viapoint.env import JointSpline

    rng = np.random.default_rng(10)
    X = elbow.layout.decode(rng.uniform(-1, 1, (4, elbow.layout.size)))
    raw = elbow.evaluate_batch(X).raw
    for b, x in enumerate(elbow.design(X)):
        motion = JointSpline(*elbow.layout.knots(x, elbow.start)).sample(raw.t[b])
        for ours, theirs in ((raw.q, motion.q), (raw.qd, motion.qd), (raw.qdd, motion.qdd)):
            np.testing.assert_allclose(ours[b], theirs, rtol=1e-12, atol=1e-12)
