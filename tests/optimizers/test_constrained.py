"""The constrained polish: each spline piece's peaks, the constraints read off them, and SLSQP
walking along the limits where BFGS creeps through the penalty's valley."""

from __future__ import annotations

import numpy as np
import pytest

from viapoint.env import Problem
from viapoint.env.core.spline import spline_coefficients
from viapoint.env.problem.limits import piece_peaks
from viapoint.env.problem.verdict import RELATIVE_TOLERANCE
from viapoint.optimizers import minimize
from viapoint.optimizers.constrained import (
    limit_constraint,
    limit_constraints,
    polish_constraints,
    pressed_on_limits,
    slsqp,
)
from viapoint.optimizers.methods import QuasiNewtonOptions
from viapoint.optimizers.objective import GRADIENT_EVALUATIONS, Objective

POLISH = {"search": False, "warm_start": False}


def test_each_pieces_peaks_are_those_of_the_spline_sampled_densely():
    """Velocity, acceleration and jerk per piece and joint, against the clamped cubic sampled at
    20,001 instants a piece (the jerk as the acceleration's difference quotient)."""
    with Problem("panda-shelf", variant="avoid") as problem:
        rng = np.random.default_rng(5)
        z = np.clip(problem.layout.encode(problem.initial_x) + 0.3 * rng.normal(size=problem.layout.size), -1, 1)
        x = problem.layout.decode(z)
        times, positions = problem.layout.knots(x, problem.start)
        peaks = piece_peaks(spline_coefficients(times[None], positions[None])[0], times)
        spline = problem.spline(x)
        for j in range(len(times) - 1):
            t = np.linspace(times[j], times[j + 1], 20001)
            motion = spline.sample(t)
            jerk = np.diff(motion.qdd, axis=0) / np.diff(t)[:, None]
            np.testing.assert_allclose(peaks["velocity"][j], np.abs(motion.qd).max(axis=0), rtol=1e-8)
            np.testing.assert_allclose(peaks["acceleration"][j], np.abs(motion.qdd).max(axis=0), rtol=1e-9)
            np.testing.assert_allclose(peaks["jerk"][j], np.abs(jerk).max(axis=0), rtol=1e-6)


def test_the_constraints_are_the_margins_the_verdict_reads():
    """The least margin of each quantity is ``1 - peak / limit`` of the report's exact peaks (the
    compiled reduction's, with the on-goal projection); none where nothing is limited."""
    with Problem("panda-table", variant="avoid") as problem:
        limits = problem.actuator_limits
        rng = np.random.default_rng(2)
        Z = np.clip(problem.layout.encode(problem.initial_x) + 0.2 * rng.normal(size=(3, problem.layout.size)), -1, 1)
        margins = limit_constraints(problem)(Z)
        pieces = problem.layout.via_points + 1
        assert margins.shape == (3, 3 * pieces * problem.dof)
        for row, z in enumerate(Z):
            metrics = problem.report(problem.layout.decode(z)).metrics
            for k, (name, metric) in enumerate((("velocity", "peak_velocity_rad_s"),
                                                 ("acceleration", "peak_acceleration_rad_s2"),
                                                 ("jerk", "peak_jerk_rad_s3"))):
                block = margins[row, k * pieces * problem.dof:(k + 1) * pieces * problem.dof]
                assert block.min() == pytest.approx(1.0 - np.max(np.asarray(metrics[metric]) / limits[name]),
                                                    abs=1e-9)
    with Problem("paper-elbow", variant="test2") as study:
        assert limit_constraints(study) is None


def test_the_constraints_read_off_an_evaluation_are_those_formed_afresh():
    """SLSQP asks the constraints where it has just scored the cost: read off that evaluation's
    designs and splines (three rows in one batch), they are the ones formed afresh, to the bit;
    the scipy form of the same constraints has the same values and a Jacobian of them."""
    with Problem("panda-table", variant="avoid") as problem:
        constraints, fresh = polish_constraints(problem), limit_constraints(problem)
        rng = np.random.default_rng(2)
        Z = np.clip(problem.layout.encode(problem.initial_x) + rng.normal(0, 0.1, (3, problem.layout.size)), -1, 1)
        batch = problem.evaluate_batch_normalized(Z, clip=False)
        np.testing.assert_array_equal(constraints.from_batch(batch), fresh(Z))
        assert constraints.count == fresh(Z).shape[1]
        scipy_form = limit_constraint(problem)
        np.testing.assert_array_equal(scipy_form["fun"](Z[0]), fresh(Z[:1])[0])
        step = 1e-7 * np.eye(problem.layout.size)[3]
        np.testing.assert_allclose(scipy_form["jac"](Z[0])[:, 3], (fresh((Z[0] + step)[None])[0] - fresh(Z[:1])[0])
                                   / 1e-7, rtol=1e-12, atol=1e-9)


def test_the_constrained_polish_keeps_the_limits_and_falls_back_to_bfgs_without_them():
    """From the two-link arm's initial plan under its velocity limits (test1-limits), SLSQP ends
    on the limits, feasible and cheaper than it began; on the study arm, which has no limits,
    the option changes nothing (BFGS polishes)."""
    with Problem("paper-two-link", variant="test1-limits") as problem:
        start = problem.evaluate(problem.initial_x).objective
        result = minimize(problem, "cmaes-bfgs", seed=0, budget=1500, options={**POLISH, "constrained": True})
        assert result.objective < start
        verdict = problem.judge(problem.report(result.x), problem.evaluate(result.x))
        assert verdict.feasible, verdict.summary()
        peak = np.max(np.asarray(problem.report(result.x).metrics["peak_velocity_rad_s"]) / 0.25)
        assert 0.99 < peak <= 1.0 + RELATIVE_TOLERANCE  # pressed on the limit, within the verdict's tolerance
    with Problem("paper-elbow", variant="test2") as study:
        plain = minimize(study, "cmaes-bfgs", seed=0, budget=600, options={**POLISH, "constrained": False})
        constrained = minimize(study, "cmaes-bfgs", seed=0, budget=600, options=POLISH)
        np.testing.assert_array_equal(constrained.x, plain.x)


def test_slsqp_asks_the_gradient_only_where_an_iteration_needs_it(monkeypatch):
    """SLSQP's line search reads the value alone: its steps are scored at one evaluation each,
    and the adjoint runs at the points its iterations start from (fewer than it scores)."""
    asked = {"scored_rows": 0, "adjoint": 0}
    for name in asked:
        method = getattr(Objective, name)

        def counted(self, z, *rest, method=method, name=name):
            asked[name] += 1 if name == "adjoint" else len(z)
            return method(self, z, *rest)

        monkeypatch.setattr(Objective, name, counted)
    with Problem("paper-two-link", variant="test1-limits") as problem:
        objective = Objective(problem, budget=600)
        slsqp(objective, [problem.layout.encode(problem.initial_x)], polish_constraints(problem),
              QuasiNewtonOptions())
    assert 0 < asked["adjoint"] < asked["scored_rows"]
    assert objective.gradients == asked["adjoint"]
    assert objective.evaluations == asked["scored_rows"] + GRADIENT_EVALUATIONS * asked["adjoint"]


def test_a_plan_on_no_limit_is_run_faster_until_one_binds():
    """iiwa-reach avoid's initial plan (4 s, far below its velocity limits) pressed on them: the
    same path, the fastest joint at its limit, a lower cost, two evaluations; a plan already on
    its limit is kept."""
    with Problem("iiwa-reach", variant="avoid") as problem:
        objective = Objective(problem, budget=10)
        z = problem.layout.encode(problem.initial_x)
        faster = pressed_on_limits(objective, z)
        assert objective.evaluations == 2 and objective(faster) < objective(z)
        before, after = (problem.design(problem.layout.decode(v)[None])[0] for v in (z, faster))
        ratio = problem.layout.split(before)[2] / problem.layout.split(after)[2]
        assert ratio > 1.5
        speeds = np.asarray(problem.report(after).metrics["peak_velocity_rad_s"]) / problem.actuator_limits["velocity"]
        assert speeds.max() == pytest.approx(1.0, abs=1e-9)
        u = np.linspace(0.0, 1.0, 101)
        np.testing.assert_allclose(problem.spline(after).sample(u * problem.layout.split(after)[2]).q,
                                   problem.spline(before).sample(u * problem.layout.split(before)[2]).q, atol=1e-9)
        assert pressed_on_limits(objective, faster) is faster
