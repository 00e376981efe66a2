"""Exports at a controller rate: the clamped spline by scipy's own, the torques by the closed-form
two-link dynamics, the ROS message's fields, the retimed timing within its limits, the CLI."""

from __future__ import annotations

import csv
import io
import json

import numpy as np
import pybullet
import pytest
from scipy.interpolate import CubicSpline

from tests.env.test_dynamics import _two_link_torque
from tests.test_cli import run_cli
from viapoint.env import Problem
from viapoint.env.motion.export import export_trajectory
from viapoint.env.motion.retime import retime_plan
from viapoint.optimizers.registry import minimize


@pytest.fixture(scope="module")
def result_file(tmp_path_factory):
    """A result as ``viapoint solve --out`` writes it."""
    from viapoint.optimizers import SolveRequest, solve

    path = tmp_path_factory.mktemp("export") / "result.json"
    path.write_text(json.dumps(solve(SolveRequest(scenario="paper-two-link", variant="test1-limits",
                                                  optimizer={"name": "bfgs"}, budget=200))))
    return path


@pytest.fixture(scope="module")
def limited_plan():
    problem = Problem("paper-two-link", variant="test1-limits")
    x = minimize(problem, "bfgs", seed=0, budget=300).x
    yield problem, x
    problem.close()


def test_the_planned_export_is_the_clamped_spline_and_its_torques(limited_plan):
    """At 500 Hz: instants 2 ms apart ending on T; q, q' and q'' equal scipy's clamped cubic
    through the knots to 1e-9, and tau the closed-form Lagrangian two-link torques to 1e-6."""
    problem, x = limited_plan
    exported = export_trajectory(problem, x, 500.0)
    times, positions = problem.layout.knots(x, problem.start)
    assert exported.t[0] == 0.0 and exported.t[-1] == pytest.approx(times[-1] - times[0], abs=1e-12)
    assert np.all(np.diff(exported.t)[:-1] == pytest.approx(1 / 500, abs=1e-12))
    assert 0 < np.diff(exported.t)[-1] <= 1 / 500 + 1e-12
    reference = CubicSpline(times - times[0], positions, bc_type="clamped")
    for order, values in enumerate((exported.q, exported.qd, exported.qdd)):
        np.testing.assert_allclose(values, reference(exported.t, order), atol=1e-9)
    expected = np.array([_two_link_torque(*row) for row in zip(exported.q, exported.qd, exported.qdd, strict=True)])
    expected += problem.scene.actuator_inertia * exported.qdd
    np.testing.assert_allclose(exported.torque, expected, rtol=1e-6, atol=1e-6)
    assert exported.joint_names == tuple(problem.scene.joint_names)


def test_the_json_is_a_ros_joint_trajectory(limited_plan):
    problem, x = limited_plan
    exported = export_trajectory(problem, x, 100.0)
    message = json.loads(exported.json())
    assert message["joint_names"] == list(problem.scene.joint_names)
    points = message["points"]
    assert len(points) == len(exported.t)
    for point, t, q, tau in zip(points, exported.t, exported.q, exported.torque, strict=True):
        assert set(point) == {"positions", "velocities", "accelerations", "effort", "time_from_start"}
        stamp = point["time_from_start"]
        assert 0 <= stamp["nanosec"] < 1_000_000_000 and isinstance(stamp["sec"], int)
        assert stamp["sec"] + 1e-9 * stamp["nanosec"] == pytest.approx(t, abs=1e-9)
        assert point["positions"] == pytest.approx(q.tolist()) and point["effort"] == pytest.approx(tau.tolist())


def test_the_retimed_export_is_the_time_optimal_one_within_its_limits(limited_plan):
    """toppra's duration (checked and stretched), the path's ends, and its velocity and torque
    limits kept at every exported instant."""
    problem, x = limited_plan
    exported = export_trajectory(problem, x, 1000.0, "retimed")
    retiming = retime_plan(problem, x)
    assert exported.t[-1] == pytest.approx(retiming.duration_s, abs=1e-12)
    assert exported.t[-1] < problem.layout.split(x)[2]
    _, positions = problem.layout.knots(x, problem.start)
    np.testing.assert_allclose(exported.q[[0, -1]], positions[[0, -1]], atol=1e-6)
    limits = problem.actuator_limits
    velocity = np.abs(exported.qd).max(axis=0) / limits["velocity"]
    torque = np.abs(exported.torque).max(axis=0) / limits["torque"]
    assert velocity.max() <= 1 + 1e-6 and torque.max() <= 1 + 1e-6
    assert max(velocity.max(), torque.max()) >= 0.99  # time-optimal: some limit binds


def test_an_export_drives_a_stock_pybullet_arm_along_its_plan():
    """The iiwa's exported plan at 1 kHz, played into PyBullet with the URDF as loaded (its joints
    damped) by a loop of this test's own: the exported torque as feed-forward plus a PD term
    (gains from PyBullet's mass matrix), one step per row; the arm follows the exported q."""
    with Problem("iiwa-reach", variant="balanced") as problem:
        exported = export_trajectory(problem, problem.initial_x, 1000.0)
        with problem.robot.urdf_file() as path:
            client = pybullet.connect(pybullet.DIRECT)
            try:
                error = _play(client, path, exported)
            finally:
                pybullet.disconnect(client)
    assert error < 1e-3


def _play(client: int, path: str, exported) -> float:
    body = pybullet.loadURDF(path, useFixedBase=True, flags=pybullet.URDF_USE_INERTIA_FROM_FILE,
                             physicsClientId=client)
    joints = list(range(pybullet.getNumJoints(body, physicsClientId=client)))
    pybullet.setGravity(0, 0, -9.81, physicsClientId=client)
    pybullet.setTimeStep(1e-3, physicsClientId=client)
    for j in [-1, *joints]:
        pybullet.changeDynamics(body, j, linearDamping=0.0, angularDamping=0.0, physicsClientId=client)
    pybullet.setJointMotorControlArray(body, joints, pybullet.VELOCITY_CONTROL, forces=[0.0] * 7,
                                       physicsClientId=client)
    for j, angle in zip(joints, exported.q[0], strict=True):
        pybullet.resetJointState(body, j, angle, physicsClientId=client)
    omega, worst = 2 * np.pi * 5.0, 0.0
    for row in range(len(exported.t) - 1):
        states = pybullet.getJointStates(body, joints, physicsClientId=client)
        q, qd = np.array([s[0] for s in states]), np.array([s[1] for s in states])
        worst = max(worst, float(np.abs(q - exported.q[row]).max()))
        mass = np.array(pybullet.calculateMassMatrix(body, exported.q[row].tolist(), physicsClientId=client))
        command = exported.torque[row] + mass @ (omega**2 * (exported.q[row] - q) + 2 * omega * (exported.qd[row] - qd))
        pybullet.setJointMotorControlArray(body, joints, pybullet.TORQUE_CONTROL, forces=command.tolist(),
                                           physicsClientId=client)
        pybullet.stepSimulation(physicsClientId=client)
    return worst


@pytest.mark.parametrize("rate", [0.0, -5.0, float("nan"), float("inf")])
def test_a_rate_that_is_not_a_rate_is_refused(limited_plan, rate):
    problem, x = limited_plan
    with pytest.raises(ValueError, match="rate_hz"):
        export_trajectory(problem, x, rate)


@pytest.mark.slow  # ~10 s of CLI processes; the API twin (tests/service) runs in make test
def test_export_from_the_command_line(tmp_path, limited_plan, result_file):
    """A result written as ``solve --out`` writes it; the CSV has t then q, qd, qdd, tau per
    joint and ends on T; rates outside 1-20,000 Hz, NaN and a wrong suffix exit 2 naming the flag."""
    result = tmp_path / "result.json"
    result.write_text(result_file.read_text())
    done = run_cli("export", str(result), "--rate", "250")
    assert done.returncode == 0, done.stderr
    written = tmp_path / "result-planned-250hz.csv"
    rows = list(csv.reader(io.StringIO(written.read_text())))
    names = limited_plan[0].scene.joint_names
    assert rows[0] == ["t"] + [f"{k}_{n}" for k in ("q", "qd", "qdd", "tau") for n in names]
    table = np.array(rows[1:], dtype=float)
    document = json.loads(result.read_text())
    assert table[-1, 0] == pytest.approx(document["metrics"]["duration_s"], rel=1e-9)
    assert table.shape[1] == 1 + 4 * len(names)
    out = tmp_path / "ros.json"
    done = run_cli("export", str(result), "--format", "json", "--timing", "retimed", "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert json.loads(out.read_text())["joint_names"] == list(names)
    for flags, named in ((["--rate", "nan"], "--rate"), (["--rate", "0.5"], "--rate"), (["--rate", "1e400"], "--rate"),
                         (["--out", str(tmp_path / "x.txt")], "--out")):
        bad = run_cli("export", str(result), *flags)
        assert bad.returncode == 2 and named in bad.stderr, bad.stderr


def test_retime_and_simulate_write_their_trajectories(tmp_path, limited_plan, result_file):
    """``retime --out`` holds the time-optimal trajectory at --rate, ending on T_toppra;
    ``simulate --out`` both replays step by step, whose plan is scipy's clamped cubic."""
    problem, result = limited_plan[0], result_file
    document = json.loads(result.read_text())
    retimed, replayed = tmp_path / "retime.json", tmp_path / "simulate.json"
    assert run_cli("retime", str(result), "--rate", "50", "--out", str(retimed)).returncode == 0
    summary = json.loads(retimed.read_text())
    stamps = [p["time_from_start"]["sec"] + 1e-9 * p["time_from_start"]["nanosec"]
              for p in summary["trajectory"]["points"]]
    assert stamps[-1] == pytest.approx(summary["time_optimal_duration_s"], abs=1e-9)
    assert np.diff(stamps)[:-1] == pytest.approx(np.full(len(stamps) - 2, 0.02), abs=1e-9)
    assert run_cli("simulate", str(result), "--rate", "200", "--out", str(replayed)).returncode == 0
    runs = json.loads(replayed.read_text())["trajectories"]
    assert runs["joint_names"] == list(problem.scene.joint_names)
    closed = runs["feed_forward_and_pd"]
    times, positions = problem.layout.knots(np.asarray(document["design_vector"]), problem.start)
    reference = CubicSpline(times - times[0], positions, bc_type="clamped")
    np.testing.assert_allclose(closed["planned_q"], reference(np.asarray(closed["t"])), atol=1e-9)
    assert np.abs(np.subtract(closed["measured_q"], closed["planned_q"])).max() < 1e-2
