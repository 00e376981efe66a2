"""The default cost grid resolves every knot interval: many via points cannot hide power peaks."""

from __future__ import annotations

import numpy as np
import pytest

from viapoint.env import Problem
from viapoint.env.problem.problem import SAMPLES_PER_GAP, SAMPLES_PER_INTERVAL
from viapoint.optimizers.front import resampled
from viapoint.optimizers.registry import minimize

WEIGHTS = {"obstacle": 0.001, "time": 0.0, "power": 1.0, "position": 1.0}


@pytest.mark.parametrize(("via_points", "samples"), [(1, 50), (2, 50), (4, 201), (8, 201), (12, 209)])
def test_the_default_grid_grows_with_the_via_points_and_the_study_keeps_its_own(via_points, samples):
    with Problem("paper-two-link", via_points=via_points) as problem:
        assert problem.samples == samples
        assert problem.dense_samples == 49 * 20 + 1  # the verdict's grid is the scenario's
        assert problem.layout.min_gap == 0.01  # the study's box as it was
        if via_points > 2:  # on average 16 samples per knot interval, 2 in the narrowest allowed
            assert samples >= SAMPLES_PER_INTERVAL * (via_points + 1) + 1
            assert (samples - 1) * problem.layout.min_gap >= SAMPLES_PER_GAP
    with Problem("paper-two-link", via_points=via_points, samples=60) as problem:
        assert problem.samples == 60  # a user's grid is kept as asked


@pytest.mark.slow  # ~15 s: two BFGS runs at a held duration; make test stays under ten minutes
def test_eight_via_points_on_the_default_grid_improve_on_two_and_the_grids_agree():
    """At T = 10 s on the two-link arm: BFGS with 8 via points, from the 2-via plan's spline
    resampled, lowers the dense grid's f3, and the cost grid it minimised agrees with it."""
    duration = 10.0
    with Problem("paper-two-link", weights=WEIGHTS, via_points=2) as two, \
            Problem("paper-two-link", weights=WEIGHTS, via_points=8) as eight:
        two.hold_duration(duration)
        x2 = minimize(two, "bfgs", seed=0, x0=two.layout.retimed(two.initial_x, duration)).x
        eight.hold_duration(duration)
        x8 = minimize(eight, "bfgs", seed=0, x0=resampled(two, x2, eight, duration)).x
        dense2, dense8 = two.report(x2), eight.report(x8)
        assert eight.judge(dense8, eight.evaluate(x8)).feasible
        assert dense8.criteria["power"] < 0.99 * dense2.criteria["power"]
        cost_grid = eight.evaluate(x8).criteria["power"]
        assert cost_grid == pytest.approx(dense8.criteria["power"], rel=0.02)
        assert np.all(np.diff(eight.layout.knots(x8, eight.start)[0]) > 0)
