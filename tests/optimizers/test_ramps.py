"""Ramp knots: the plan on ``m - 2`` via points, the same trajectory on m, and the time it saves."""

from __future__ import annotations

import numpy as np
import pytest

from viapoint.env import Problem
from viapoint.env.motion.retime import retime_plan
from viapoint.optimizers import minimize
from viapoint.optimizers.ramps import RAMP, ramps_apply, with_ramps


@pytest.fixture(scope="module")
def iiwa_avoid():
    with Problem("iiwa-reach", variant="avoid", via_points=3) as problem:
        yield problem


def test_a_view_on_fewer_via_points_shares_the_scene_and_scales_its_costs_alike(iiwa_avoid):
    view = iiwa_avoid.with_via_points(1)
    assert view.layout.via_points == 1 and iiwa_avoid.layout.via_points == 3
    assert view.scene is iiwa_avoid.scene and view.scaling is iiwa_avoid.scaling
    t = np.linspace(0.0, iiwa_avoid.scenario.reference_duration, 301)
    np.testing.assert_allclose(view.spline(view.initial_x).sample(t).q,
                               iiwa_avoid.spline(iiwa_avoid.initial_x).sample(t).q, atol=1e-12)
    # the same plan costs the same on both, to the cost grids' difference (50 and 201 samples)
    assert view.evaluate(view.initial_x).objective == pytest.approx(
        iiwa_avoid.evaluate(iiwa_avoid.initial_x).objective, rel=2e-2)
    view.close()  # closes nothing: the problem still evaluates
    assert np.isfinite(iiwa_avoid.evaluate(iiwa_avoid.initial_x).objective)


def test_ramp_knots_keep_the_plan_and_go_near_each_end(iiwa_avoid):
    view = iiwa_avoid.with_via_points(1)
    rng = np.random.default_rng(3)
    straight = view.spline(view.initial_x)
    duration, final = view.layout.split(view.initial_x)[2:]
    for fraction in (0.5, 0.03, 0.985):  # a via point in the middle, and one in each end interval
        via = straight.sample(np.array([fraction * duration])).q + rng.uniform(-0.02, 0.02, (1, view.dof))
        x = view.layout.join([fraction * duration], via, duration, final)
        ramped = with_ramps(view, x, iiwa_avoid)
        times = iiwa_avoid.layout.split(ramped)[0] / duration
        assert np.diff(np.concatenate([[0.0], times, [1.0]])).min() >= iiwa_avoid.layout.min_gap - 1e-12
        assert np.isclose(times, fraction, rtol=0, atol=1e-12).any()
        if fraction == 0.5:
            np.testing.assert_allclose(times, [RAMP, 0.5, 1 - RAMP])
        if fraction == 0.03:  # as near RAMP as the gap allows
            np.testing.assert_allclose(times, [0.03 - iiwa_avoid.layout.min_gap, 0.03, 1 - RAMP])
        t = np.linspace(0.0, duration, 997)
        before, after = view.spline(x).sample(t), iiwa_avoid.spline(ramped).sample(t)
        for old, new in zip((before.q, before.qd, before.qdd), (after.q, after.qd, after.qdd), strict=True):
            np.testing.assert_allclose(new, old, atol=1e-9 * max(1.0, np.abs(old).max()))


def test_ramps_apply_only_to_limited_arms_weighing_time_on_three_via_points_or_more(iiwa_avoid):
    assert ramps_apply(iiwa_avoid)
    assert not ramps_apply(iiwa_avoid.with_via_points(2))
    with Problem("paper-elbow", variant="test2", via_points=3) as study:  # no limits
        assert not ramps_apply(study)
    with Problem("iiwa-reach", variant="avoid", via_points=3, weights={"time": 0.0}) as timeless:
        assert not ramps_apply(timeless)


@pytest.mark.slow  # ~15 s: two runs of 4,000 evaluations, one on a 201-sample cost grid
def test_with_ramp_knots_the_plan_runs_near_its_paths_fastest_timing(iiwa_avoid):
    """iiwa-reach avoid (3 via points): planned on one and polished with ramp knots (SLSQP, the
    limits held as constraints, in both), within 5 % of its path's time-optimal duration and
    feasible, on the default budget; the search on all three ends within 10 %, further from it.
    (Since the branch restart the search on all three ends cheaper on this seed, 2.52 against
    2.81, and costlier on seeds 1 and 2, 3.70 against 2.31 and 2.84 against 1.88: README.)"""
    plain = minimize(iiwa_avoid, "cmaes-bfgs", seed=0, options={"ramps": False})
    ramped = minimize(iiwa_avoid, "cmaes-bfgs", seed=0)
    ratios = {}
    for name, result in (("plain", plain), ("ramped", ramped)):
        ratios[name] = iiwa_avoid.layout.split(result.x)[2] / retime_plan(iiwa_avoid, result.x).duration_s
    verdict = iiwa_avoid.judge(iiwa_avoid.report(ramped.x), iiwa_avoid.evaluate(ramped.x))
    assert verdict.feasible, verdict.summary()
    assert ratios["ramped"] <= 1.05 and ratios["plain"] <= 1.1
    assert ratios["ramped"] < ratios["plain"]
    assert "then polished with ramp knots" in ramped.message
    assert ramped.evaluations <= 4000 and ramped.history[-1][1] == pytest.approx(ramped.objective)
