"""Plans replayed in PyBullet's forward dynamics: tracked, consistent, and honest about limits."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.test_cli import run_cli
from viapoint.env import Problem
from viapoint.env.motion.simulate import replay, simulate
from viapoint.optimizers.registry import minimize


@pytest.fixture(scope="module", params=[("paper-two-link", "test2"), ("paper-elbow", "test3")])
def study_plan(request):
    scenario, variant = request.param
    problem = Problem(scenario, variant=variant)
    x = minimize(problem, "bfgs").x
    yield problem, x
    problem.close()


def test_feed_forward_and_pd_track_a_study_solution(study_plan):
    problem, x = study_plan
    run = simulate(problem, x).summary()["feed_forward_and_pd"]
    assert max(run["max_error_rad"]) < 1e-3
    assert run["ee_error_m"] < 1e-3
    assert run["first_contact_s"] is None and not run["saturated"]


def test_open_loop_error_is_the_integrators_and_vanishes_with_the_step(study_plan):
    """Feed-forward only, the plan's torques carry the arm along it up to the integrator's
    first-order error: halving the step halves the deviation over the first half second.
    A wrong mass, gravity or Coriolis term would leave an error that does not shrink."""
    problem, x = study_plan
    deviations = []
    for rate in (1000.0, 2000.0):
        run = replay(problem, x, feedback=False, rate_hz=rate)
        early = run.t <= 0.5
        deviations.append(np.abs(run.measured - run.planned)[early].max())
    assert deviations[0] < 1e-3
    assert deviations[0] / deviations[1] == pytest.approx(2.0, rel=0.05)


def test_torques_beyond_a_limit_are_reported_as_saturating(study_plan):
    problem, x = study_plan
    peak = np.max(np.abs(problem.report(x).torque), axis=0)
    limits = 0.7 * peak
    run = replay(problem, x, limits=limits)
    summary = run.summary(limits)
    assert summary["saturated"] and summary["saturated_share"] > 0
    assert max(summary["torque_over_limit"]) <= 1.0 + 1e-12  # the commands were clipped
    assert max(summary["max_error_rad"]) > 1e-2  # and the arm no longer follows


def test_a_colliding_plan_touches_the_obstacle_in_simulation():
    with Problem("iiwa-reach") as problem:  # its initial motion hits both obstacles
        assert problem.report(problem.initial_x).metrics["collision"]
        run = replay(problem, problem.initial_x)
    assert run.first_contact_s is not None and 0 < run.first_contact_s < run.t[-1]


@pytest.mark.slow  # ~8 s of CLI processes; POST /jobs/{id}/simulate (tests/service) runs in make test
def test_simulate_from_the_command_line(tmp_path):
    result = tmp_path / "result.json"
    assert run_cli("solve", "--scenario", "paper-two-link", "--variant", "test2", "--out", str(result)).returncode == 0
    summary, figure = tmp_path / "sim.json", tmp_path / "sim.png"
    done = run_cli("simulate", str(result), "--out", str(summary), "--figure", str(figure))
    assert done.returncode == 0, done.stderr
    assert "feed-forward + PD: max joint error" in done.stdout
    document = json.loads(summary.read_text())
    assert max(document["feed_forward_and_pd"]["max_error_rad"]) < 1e-3
    assert figure.stat().st_size > 10_000


@pytest.mark.parametrize(
    ("content", "message"),
    [(None, "no such file"), ("{not json", "is not JSON"), ('{"kind": "front"}', "not the result of one solve"),
     ('{"design_vector": [1], "request": {"scenario": 3}}', "request is not valid")],
)
def test_simulate_refuses_what_is_not_a_result(tmp_path, content, message):
    path = tmp_path / "result.json"
    if content is not None:
        path.write_text(content)
    done = run_cli("simulate", str(path))
    assert done.returncode == 2 and message in done.stderr


def test_open_loop_error_halves_with_the_step_on_the_iiwa():
    """The README's "2.00× on both study arms and the iiwa", for the iiwa: its initial plan,
    feed-forward only, at 1 and 2 kHz."""
    with Problem("iiwa-reach", variant="balanced") as problem:
        deviations = []
        for rate in (1000.0, 2000.0):
            run = replay(problem, problem.initial_x, feedback=False, rate_hz=rate)
            early = run.t <= 0.5
            deviations.append(np.abs(run.measured - run.planned)[early].max())
    assert deviations[0] < 1e-3
    assert deviations[0] / deviations[1] == pytest.approx(2.0, rel=0.05)
