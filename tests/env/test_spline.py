"""The clamped cubic spline: interpolation, clamped ends and C2 continuity."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from viapoint.env import JointSpline


@st.composite
def knots(draw):
    count = draw(st.integers(2, 6))
    joints = draw(st.integers(1, 4))
    gaps = draw(arrays(float, count - 1, elements=st.floats(0.05, 5.0)))
    times = np.concatenate([[0.0], np.cumsum(gaps)])
    values = draw(arrays(float, (count, joints), elements=st.floats(-3.0, 3.0)))
    return times, values


@settings(max_examples=60, deadline=None)
@given(knots())
def test_passes_through_knots_and_is_clamped(data):
    times, values = data
    motion = JointSpline(times, values).sample(times)
    np.testing.assert_allclose(motion.q, values, atol=1e-9)
    np.testing.assert_allclose(motion.qd[[0, -1]], 0.0, atol=1e-9)


def _one_sided(spline: JointSpline, t: float, h: float):
    """Limits of q, qd, qdd at ``t`` from one side (h < 0: left, h > 0: right).

    Within a segment q is cubic, qd quadratic and qdd linear, so polynomial
    extrapolation from three inner samples gives the one-sided limits exactly.
    """
    rows = [spline.sample(np.array([t + k * h])) for k in (1, 2, 3)]
    q = 4 * rows[0].q - 6 * rows[1].q + 4 * rows[2].q - spline.sample(np.array([t + 4 * h])).q
    qd = 3 * rows[0].qd - 3 * rows[1].qd + rows[2].qd
    qdd = 2 * rows[0].qdd - rows[1].qdd
    return q, qd, qdd


@settings(max_examples=60, deadline=None)
@given(knots())
def test_spline_is_c2_across_knots(data):
    times, values = data
    spline = JointSpline(times, values)
    h = 1e-3 * np.min(np.diff(times))
    for t in times[1:-1]:
        left, right = _one_sided(spline, t, -h), _one_sided(spline, t, h)
        for a, b in zip(left, right, strict=True):
            scale = 1.0 + np.abs(a).max()
            np.testing.assert_allclose(a, b, atol=1e-6 * scale)


def test_two_knots_give_the_rest_to_rest_cubic():
    spline = JointSpline(np.array([0.0, 2.0]), np.array([[0.5], [1.5]]))
    t = np.linspace(0.0, 2.0, 9)
    s = t / 2.0
    np.testing.assert_allclose(spline.sample(t).q[:, 0], 0.5 + (3 * s**2 - 2 * s**3), atol=1e-12)
    np.testing.assert_allclose(spline.sample(t).qdd[:, 0], (6 - 12 * s) / 4.0, atol=1e-12)


@pytest.mark.parametrize(
    ("times", "values", "message"),
    [
        ([0.0, 1.0, 1.0], [[0], [1], [2]], "strictly increasing"),
        ([0.0, np.nan], [[0], [1]], "finite"),
        ([0.0, 1.0], [[0], [np.inf]], "finite"),
        ([0.0], [[0]], "at least two"),
        ([0.0, 1.0], [[0], [1], [2]], "one row per knot"),
    ],
)
def test_bad_knots_are_rejected(times, values, message):
    with pytest.raises(ValueError, match=message):
        JointSpline(np.array(times, dtype=float), np.array(values, dtype=float))


@settings(max_examples=60, deadline=None)
@given(knots())
def test_matches_scipy_clamped_cubic_spline(data):
    """Our tridiagonal solve against scipy's independent implementation."""
    from scipy.interpolate import CubicSpline

    times, values = data
    ours = JointSpline(times, values).sample(np.linspace(times[0], times[-1], 97))
    theirs = CubicSpline(times, values, bc_type="clamped", axis=0)
    t = ours.t
    scale = 1.0 + np.abs(theirs(t, 2)).max()
    np.testing.assert_allclose(ours.q, theirs(t), atol=1e-9 * scale)
    np.testing.assert_allclose(ours.qd, theirs(t, 1), atol=1e-9 * scale)
    np.testing.assert_allclose(ours.qdd, theirs(t, 2), atol=1e-8 * scale)
