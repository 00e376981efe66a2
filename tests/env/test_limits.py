"""Actuator limits: from the URDF, the scenario or a variant; exact velocity checks; they set
the minimum-time motion when they bind."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from viapoint.env import Problem, ScenarioError, load_scenario, parse_scenario
from viapoint.env.problem.verdict import CHECK_INSTANTS, RELATIVE_TOLERANCE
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
        assert plain.actuator_limits.applied() == []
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


def test_the_limits_applied_say_where_they_come_from():
    with Problem("panda-shelf", variant="avoid") as panda:
        limits = panda.actuator_limits.as_dict()
        assert panda.actuator_limits.applied() == ["velocity", "acceleration", "jerk", "torque", "torque_rate"]
        assert all(limits[q]["source"].startswith("robot data: franka-panda.yaml, Franka") for q in limits)
        assert limits["acceleration"]["values"] == [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]
        assert limits["jerk"]["unit"] == "rad/s^3"
        assert limits["torque_rate"]["values"] == [1000.0] * 7 and limits["torque_rate"]["unit"] == "N m/s"
    with Problem("iiwa-reach") as iiwa:
        assert iiwa.actuator_limits.applied() == ["velocity", "torque"]  # KUKA publishes no acceleration limits
        assert iiwa.actuator_limits.sources["torque"].startswith("robot data: kuka-iiwa.yaml")
    with Problem("paper-two-link", variant="test1-limits") as limited:
        assert limited.actuator_limits.sources["velocity"] == "scenario: variants.test1-limits.velocity_limits"


def test_acceleration_and_jerk_peaks_are_exact_over_the_spline():
    """The reported peaks against a sampling 10x finer than the limit check (the acceleration is
    linear on each piece, the jerk constant: the finest sampling reaches both)."""
    with Problem("panda-shelf", variant="avoid", via_points=2) as problem:
        x = problem.design(_points(problem)[1])  # the final configuration on the goal, as evaluated
        metrics = problem.report(x).metrics
        motion = problem.spline(x).sample(np.union1d(np.linspace(0, problem.layout.split(x)[2], 200001),
                                                     problem.layout.knots(x, problem.start)[0]))
        np.testing.assert_allclose(metrics["peak_acceleration_rad_s2"], np.abs(motion.qdd).max(axis=0), rtol=1e-9)
        jerk = np.abs(np.diff(motion.qdd, axis=0) / np.diff(motion.t)[:, None]).max(axis=0)
        np.testing.assert_allclose(metrics["peak_jerk_rad_s3"], jerk, rtol=1e-5)


def _points(problem: Problem) -> list[np.ndarray]:
    z0 = problem.layout.encode(problem.initial_x)
    rng = np.random.default_rng(3)
    return [problem.initial_x, problem.layout.decode(np.clip(z0 + 0.2 * rng.normal(size=z0.size), -0.95, 0.95))]


def test_the_acceleration_limit_is_judged_on_the_exact_peak():
    """The same path in less time: accelerations grow by the square of the speed-up; limits 2 %
    under a design's peaks are broken by 2 %, and the verdict says so."""
    scenario = load_scenario("panda-shelf")
    with Problem(scenario, variant="avoid") as problem:
        x = problem.initial_x
        peak = np.asarray(problem.report(x).metrics["peak_acceleration_rad_s2"])
        duration = problem.layout.split(x)[2]
        faster = problem.layout.retimed(x, 0.8 * duration)
        np.testing.assert_allclose(problem.report(faster).metrics["peak_acceleration_rad_s2"], peak / 0.64, rtol=1e-9)
        assert "acceleration_limit" not in problem.judge(problem.report(x)).violations
    limits = np.maximum(peak, 1e-3 + peak.max()) / 1.02  # one joint at 1.02 times its limit, the others below
    limits[0] = peak[0] / 1.02
    variant = scenario.variants["avoid"].model_copy(update={"acceleration_limits": limits.tolist()})
    with Problem(scenario.model_copy(update={"variants": {"slow": variant}}), variant="slow") as problem:
        verdict = problem.judge(problem.report(x))  # (the obstacle-free initial design is in collision too)
        assert verdict.reasons[verdict.violations.index("acceleration_limit")] == (
            f"2 % above the limit: joint 1 at {peak[0]:.4g} rad/s² against {limits[0]:.4g}")


def test_torque_limits_are_checked_between_the_dense_samples():
    """The report's peak torques are PyBullet's on the check's 20,001 instants and the knots (at
    least the dense grid's); a limit just under them and over the dense grid's is broken, in the report's verdict
    and in the environment's (``violations``) alike."""
    scenario = load_scenario("panda-shelf")
    with Problem(scenario, variant="avoid", via_points=2, final="free") as problem:
        z = problem.layout.encode(problem.initial_x)  # a quick swing: its torque peaks lie between samples
        z = np.clip(z + 0.3 * np.random.default_rng(5).normal(size=z.size), -0.95, 0.95)
        z[problem.layout.size - problem.dof - 1] = -1.0
        x = problem.layout.decode(z)
        # the check's instants and the knots, where the torque's slope jumps (here 2e-5 higher)
        t = np.union1d(np.linspace(0.0, problem.layout.split(x)[2], CHECK_INSTANTS),
                       problem.layout.knots(x, problem.start)[0])
        motion = problem.spline(x).sample(t)
        independent = np.abs(problem.scene.inverse_dynamics(motion.q, motion.qd, motion.qdd)).max(axis=0)
        checked = np.asarray(problem.report(x).metrics["peak_torque_Nm"])
        np.testing.assert_allclose(checked, independent, rtol=1e-6)
        dense = problem.evaluate_batch(x[None], problem.dense_samples, 1).metrics["peak_torque_Nm"][0]
        assert np.all(checked >= dense)
        joint = int(np.argmax((checked - dense) / checked))
        gap = (checked[joint] - dense[joint]) / checked[joint]
    assert gap > 2e-4, "the design's peak lies on the dense grid: no test of the check"
    limits = [1e3] * 7
    limits[joint] = 0.5 * (checked[joint] + dense[joint]) / (1 + RELATIVE_TOLERANCE)
    variant = scenario.variants["avoid"].model_copy(update={"torque_limits": limits})
    scenario = scenario.model_copy(update={"variants": {"between": variant}})
    with Problem(scenario, variant="between", via_points=2, final="free") as problem:
        assert "torque_limit" in problem.judge(problem.report(x)).violations
        assert problem.violations(problem.evaluate_batch(x[None]))["torque_limit"][0]


def test_the_torque_rate_is_checked_on_both_sides_of_every_knot():
    """The report's peak torque rates against an independent reading: PyBullet's torques on a grid
    ten times finer than the check, differenced; a limit between that peak and 0.9 of it is broken,
    in the report's verdict and in the environment's alike, and a limit above it is not."""
    scenario = load_scenario("panda-shelf")
    with Problem(scenario, variant="avoid", via_points=2) as problem:
        x = problem.layout.retimed(problem.initial_x, 0.5 * problem.scenario.reference_duration)
        times = problem.layout.knots(x, problem.start)[0]
        t = np.union1d(np.linspace(0.0, times[-1], 10 * CHECK_INSTANTS), times)
        motion = problem.spline(x).sample(t)
        torque = problem.scene.inverse_dynamics(motion.q, motion.qd, motion.qdd)
        independent = np.abs(np.diff(torque, axis=0) / np.diff(t)[:, None]).max(axis=0)
        metrics = problem.report(x).metrics
        np.testing.assert_allclose(metrics["peak_torque_rate_Nm_s"], independent, rtol=1e-4)
        assert metrics["torque_rate_limit_violation"] == 0.0  # 1000 N m/s: far above this motion's
    peak = np.asarray(metrics["peak_torque_rate_Nm_s"])
    for share, broken in ((0.95, True), (1.01, False)):
        variant = scenario.variants["avoid"].model_copy(update={"torque_rate_limits": (share * peak).tolist()})
        limited = scenario.model_copy(update={"variants": {"rate": variant}})
        with Problem(limited, variant="rate", via_points=2) as problem:
            verdict = problem.judge(problem.report(x))
            assert ("torque_rate_limit" in verdict.violations) is broken
            assert problem.violations(problem.evaluate_batch(x[None]))["torque_rate_limit"][0] == broken
            if broken:
                assert "N m/s against" in verdict.reasons[verdict.violations.index("torque_rate_limit")]


def test_the_fastest_rest_to_rest_motion_is_a_lower_bound_toppra_meets_on_a_straight_line():
    """fastest_rest_to_rest is the slowest joint's bang-coast-bang: toppra's timing of the straight
    line between the two configurations is never quicker, and equals it when one joint binds
    both its velocity and its acceleration first."""
    from viapoint.env.motion.retime import retime
    from viapoint.env.problem.limits import fastest_rest_to_rest

    rng = np.random.default_rng(4)
    velocity, acceleration = np.array([1.0, 2.0, 1.5]), np.array([3.0, 8.0, 4.0])
    for distance in (rng.uniform(0.2, 2.0, 3), np.array([2.0, 0.5, 0.3]), np.array([0.05, 0.01, 0.02])):
        bound = fastest_rest_to_rest(-distance, velocity, acceleration)
        line = retime(np.array([0.0, 1.0]), np.vstack([np.zeros(3), distance]), velocity=velocity,
                      acceleration=acceleration)
        assert bound <= line.duration_s * (1 + 1e-9)
        if np.argmax(distance / velocity) == np.argmax(distance / acceleration) and distance[0] == 2.0:
            assert bound == pytest.approx(2.0 / 1.0 + 1.0 / 3.0) and line.duration_s == pytest.approx(bound, rel=2e-3)
    assert fastest_rest_to_rest(np.array([0.2]), None, np.array([2.0])) == pytest.approx(2 * np.sqrt(0.1))
    assert fastest_rest_to_rest(np.array([0.2]), np.array([0.5]), None) == pytest.approx(0.4)
    assert fastest_rest_to_rest(np.array([0.2]), None, None) is None


def test_a_limited_arm_is_bounded_and_scaled_by_its_limits_and_the_study_by_its_box():
    """The Panda's shortest duration is half the fastest its limits allow between start and goal,
    well under 0.5 T_ref, its time criterion is scaled by that fastest duration, and its avoid
    plan ends below 0.5 T_ref within every limit; the study's arms, without limits, keep
    [0.5, 2] T_ref and the scale T_ref², and a scenario's own duration_bounds stay its own."""
    from viapoint.env.problem.limits import fastest_rest_to_rest

    with Problem("panda-table", variant="avoid") as panda:
        reference = panda.scenario.reference_duration
        limits = panda.actuator_limits
        fastest = fastest_rest_to_rest(panda.initial_x[-7:] - panda.start, limits["velocity"], limits["acceleration"])
        assert panda.layout.duration_range == pytest.approx((0.5 * fastest, 2.0 * reference))
        assert panda.layout.duration_range[0] < 0.25 * reference
        assert panda.scaling.references["time"] == pytest.approx(fastest**2, rel=1e-12)
        x = minimize(panda, "cmaes", seed=0).x
        assert panda.layout.split(x)[2] < 0.5 * reference
        assert panda.judge(panda.report(x), panda.evaluate(x)).feasible
    for variant in ("test1", "test2", "test3"):
        with Problem("paper-two-link", variant=variant) as study:
            reference = study.scenario.reference_duration
            assert study.layout.duration_range == (0.5 * reference, 2.0 * reference)
            assert study.scaling.references["time"] == reference**2
    bounded = load_scenario("panda-table").model_copy(update={"duration_bounds": (3.0, 6.0)})
    with Problem(bounded, variant="avoid") as problem:
        assert problem.layout.duration_range == (3.0, 6.0)
