"""Peers (ompl:NAME): another tool's path, timed by toppra and judged as viapoint's own plans."""

from __future__ import annotations

import numpy as np
import pytest

from viapoint.env import Problem
from viapoint.env.motion.retime import retime
from viapoint.experiments.suite import instances, load_suite
from viapoint.optimizers import SolveRequest, optimizer_spec, solve
from viapoint.optimizers.peers import path_clearance, peer_design
from viapoint.optimizers.peers.motion import _chord
from viapoint.optimizers.peers.ompl import collision_free, goal_configuration


@pytest.fixture(scope="module")
def shelf():
    with Problem("panda-shelf", variant="balanced", via_points=20) as problem:
        yield problem


def test_peers_are_named_checked_and_get_their_via_points():
    with pytest.raises(ValueError, match=r"OMPL planners offered: .*RRTConnect"):
        optimizer_spec("ompl:NoSuchPlanner")
    with pytest.raises(ValueError, match="ompl:NAME"):
        SolveRequest(scenario="panda-shelf", optimizer={"name": "RRTConnect"})
    with pytest.raises(ValueError, match=r"optimizer options: ompl:RRTConnect\.time_limit_s"):
        SolveRequest(scenario="panda-shelf", optimizer={"name": "ompl:RRTConnect",
                                                        "options": {"time_limit_s": float("nan")}})
    request = SolveRequest(scenario="panda-shelf", optimizer={"name": "ompl:RRTConnect"})
    assert request.problem_via_points == 20  # the peer's spline follows toppra's timing with 20
    assert SolveRequest(scenario="panda-shelf", via_points=4,
                        optimizer={"name": "ompl:RRTConnect"}).problem_via_points == 4
    assert SolveRequest(scenario="panda-shelf").problem_via_points is None  # the variant's own


def test_a_peers_plan_is_toppras_timing_of_its_path_followed_by_the_spline(shelf):
    """Start -> halfway raised -> final: the plan passes through toppra's states at its knots, stays
    within 0.02 rad of toppra's timing between them, keeps every limit, and is slower than
    toppra by exactly the stretch it reports."""
    final = shelf.initial_x[-shelf.dof:]
    middle = 0.5 * (shelf.start + final)
    middle[1] -= 0.4  # shoulder back: up and over the shelf's board
    waypoints = np.array([shelf.start, middle, final])
    assert path_clearance(shelf, waypoints) > 0
    motion = peer_design(shelf, waypoints)
    limits = shelf.actuator_limits
    timing = retime(_chord(waypoints), waypoints, velocity=limits["velocity"],
                    acceleration=limits["acceleration"], torque=limits["torque"],
                    inverse_dynamics=shelf.evaluator.torques)
    assert motion.toppra_duration_s == pytest.approx(timing.duration_s, rel=1e-9)
    duration = shelf.layout.split(motion.x)[2]
    assert motion.spline_stretch >= 1.0
    assert duration == pytest.approx(motion.spline_stretch * timing.duration_s, rel=1e-9)
    # the plan at time s t is toppra's timing at t
    t = np.linspace(0.0, timing.duration_s, 2001)
    planned = shelf.spline(motion.x).sample(t * motion.spline_stretch).q
    assert np.max(np.abs(planned - timing.state(t)[0])) < 0.02
    report = shelf.report(motion.x)
    verdict = shelf.judge(report)
    assert verdict.feasible, verdict.summary()
    assert report.metrics["mesh_clearance_m"] > 0  # PyBullet's meshes
    assert 1.0 <= motion.spline_stretch < 1.3


def test_a_peer_needs_limits_to_time_its_path():
    with Problem("paper-two-link", variant="test2", via_points=20) as problem:
        final = problem.initial_x[-problem.dof:]
        with pytest.raises(ValueError, match="no velocity, acceleration or torque limits"):
            peer_design(problem, np.array([problem.start, final]))


@pytest.mark.slow
@pytest.mark.parametrize("planner", ["ompl:RRTConnect", "ompl:BITstar"])
def test_an_ompl_planners_result_is_a_viapoint_result(planner):
    result = solve(SolveRequest(scenario="panda-shelf", variant="balanced",
                                optimizer={"name": planner, "options": {"time_limit_s": 2.0}}))
    assert result["feasible"], result["verdict"]["summary"]
    assert result["via_points"] == 20 and result["evaluations"] == 2  # the start, then the plan
    assert result["first_feasible"]["evaluations"] == 2
    metrics = result["metrics"]
    assert metrics["mesh_clearance_m"] > 0
    # toppra's timing of the same path, slowed only as much as the spline needs
    assert 1.0 - 1e-3 <= metrics["duration_over_time_optimal"] < 1.3
    assert planner.removeprefix("ompl:") in result["message"] and "toppra" in result["message"]


def test_a_planner_heads_for_a_collision_free_goal_configuration():
    """On this instance the initial plan's final configuration is inside an obstacle; the planner's
    goal is another inverse-kinematics solution, on the goal and clear."""
    instance = next(i for i in instances(load_suite("default"), quick=True) if i.family == "iiwa-easy")
    with instance.problem() as problem:
        assert not collision_free(problem, problem.initial_x[-problem.dof:][None])[0]
        goal = goal_configuration(problem)
        assert collision_free(problem, goal[None])[0]
        assert np.linalg.norm(problem.end_effector(goal) - problem.goal) < 1e-6
        assert np.all((goal >= problem.limits[:, 0]) & (goal <= problem.limits[:, 1]))


def test_drake_is_named_and_checked():
    with pytest.raises(ValueError, match="Drake planners offered: kto"):
        optimizer_spec("drake:gcs")
    with pytest.raises(ValueError, match=r"optimizer options: drake:kto\.margin_m"):
        SolveRequest(scenario="panda-shelf", optimizer={"name": "drake:kto", "options": {"margin_m": -1.0}})
    request = SolveRequest(scenario="panda-shelf", optimizer={"name": "drake:kto"})
    assert request.problem_via_points == 20
    assert not optimizer_spec("drake:kto").stochastic  # SNOPT has no seed


@pytest.mark.parametrize("scenario", ["panda-shelf", "panda-can", "iiwa-reach"])
def test_drakes_scene_is_the_hot_paths_robot_and_obstacles(scenario):
    """Drake's own kinematics and distance queries (FCL), on the plant built from the same URDF and
    the hot path's shapes, against the hot path's kernels: the tool point to 1e-9 m, and every
    distance to 0.5 mm beyond the spread of the hulls' roundings (Drake adds the largest hull
    rounding to all links, so it is never farther, to its GJK's 1e-6 m, and nearer by at most
    the largest rounding less the smallest: the Panda's fingers, fitted tighter, 2.7 mm),
    with the same sign wherever the margin is clear of that."""
    from viapoint.optimizers.peers.drake_scene import drake_scene

    with Problem(scenario) as problem:
        scene = drake_scene(problem)
        plant, context = scene.plant, scene.plant_context
        tool = plant.GetFrameByName(problem.scene.ee_link_name)
        rng = np.random.default_rng(7)
        low, high = problem.limits.T
        configurations = low + (high - low) * rng.random((100, problem.dof))
        ours = problem.evaluator.distances(configurations, problem.obstacle_centres(),
                                           problem.obstacle_rotations()).min(axis=1)
        theirs = np.array([scene.distances(q).min() for q in configurations])
        assert np.all(theirs <= ours + 1e-5)  # FCL's GJK stops at about 1e-6 m
        roundings = [shape.hull_radius for shape in problem.evaluator.shapes if len(shape.hull)]
        spread = scene.rounding - min(roundings)
        assert spread < 3e-3 and np.all(theirs >= ours - spread - 5e-4)
        clear = np.abs(ours) > spread + 1e-3
        assert np.all((theirs[clear] > 0) == (ours[clear] > 0)) and 0 < np.mean(ours < 0) < 1
        for q in configurations[:10]:
            plant.SetPositions(context, scene.to_plant(q))
            pose = plant.CalcRelativeTransform(context, plant.world_frame(), tool)
            assert np.allclose(pose.multiply(problem.evaluator.kernel_model.ee_offset), problem.end_effector(q),
                               atol=1e-9)


@pytest.mark.slow
def test_drake_kto_result_is_a_viapoint_result():
    result = solve(SolveRequest(scenario="panda-shelf", variant="balanced", optimizer={"name": "drake:kto"}))
    assert result["feasible"], result["verdict"]["summary"]
    assert result["via_points"] == 20 and result["evaluations"] == 2
    assert "SNOPT" in result["message"] and "kto" in result["message"]
    # its own least duration, under the limits: well below the initial trajectory's
    with Problem("panda-shelf", variant="balanced", via_points=20) as problem:
        initial = problem.layout.split(problem.initial_x)[2]
        duration = result["trajectory"]["knot_times"][-1]
        assert problem.duration_range[0] <= duration < 0.5 * initial


def test_the_batched_motion_check_is_ompls_own(shelf):
    """OMPL's DiscreteMotionValidator asks the validity checker state by state; ours checks a
    motion's states in three batches. On 300 random motions of the shelf scene (some clear, some
    not) both give the same answer."""
    from ompl import base

    from viapoint.optimizers.peers.ompl import _batched_motions, joint_space

    n, limits = shelf.dof, shelf.limits
    poses = shelf.obstacle_centres(), shelf.obstacle_rotations()
    space = joint_space(base, limits)
    information = base.SpaceInformation(space)
    information.setStateValidityChecker(lambda state: bool(collision_free(
        shelf, np.fromiter((state[i] for i in range(n)), float, n)[None], poses)[0]))
    information.setStateValidityCheckingResolution(0.001)
    information.setup()
    rng = np.random.default_rng(3)
    final = shelf.initial_x[-n:]
    ends = [(shelf.start, final)] + [(shelf.start + rng.normal(0, 0.3, n), final + rng.normal(0, 0.3, n))
                                     for _ in range(299)]
    states = []
    for a, b in ends:
        pair = space.allocState(), space.allocState()
        for state, q in zip(pair, (np.clip(a, *limits.T), np.clip(b, *limits.T)), strict=True):
            for i in range(n):
                state[i] = float(q[i])
        states.append(pair)
    stock = [information.checkMotion(*pair) for pair in states if information.isValid(pair[0])]
    validator = _batched_motions(base, information, space, shelf, poses)
    ours = [validator.checkMotion(*pair) for pair in states if information.isValid(pair[0])]
    assert ours == stock
    assert 0.1 < np.mean(stock) < 0.9  # both kinds of motion were asked
