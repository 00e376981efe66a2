"""Exports at a controller rate: the clamped spline by scipy's own, the torques by the closed-form
two-link dynamics, the ROS message's fields, the retimed timing within its limits, the CLI."""

from __future__ import annotations

import csv
import io
import json

import numpy as np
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
    """toppra's duration, the path's ends, and its velocity and torque limits kept to the grid's
    resolution (tests/env/test_retime.py measures it)."""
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
    assert velocity.max() <= 1 + 5e-3 and torque.max() <= 1 + 1e-2
    assert max(velocity.max(), torque.max()) >= 0.99  # time-optimal: some limit binds


@pytest.mark.parametrize("rate", [0.0, -5.0, float("nan"), float("inf")])
def test_a_rate_that_is_not_a_rate_is_refused(limited_plan, rate):
    problem, x = limited_plan
    with pytest.raises(ValueError, match="rate_hz"):
        export_trajectory(problem, x, rate)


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
