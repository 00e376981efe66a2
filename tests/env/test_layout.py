"""The design vector: every point of the normalised box is a valid trajectory."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from viapoint.env import DesignLayout, JointSpline

LIMITS = np.array([[-1.7, 1.7], [-2.967, 2.967], [-3.0, 3.0]])


def _layout(m: int) -> DesignLayout:
    return DesignLayout(m, LIMITS, (5.0, 20.0), 0.01)


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 6).flatmap(lambda m: st.tuples(st.just(m), arrays(
    float, _layout(m).size, elements=st.floats(-1.0, 1.0)))))
def test_every_box_point_decodes_to_a_valid_trajectory(case):
    m, z = case
    layout = _layout(m)
    x = layout.decode(z)
    layout.validate(x)  # raises if invalid
    start = np.zeros(3)
    times, positions = layout.knots(x, start)
    duration = times[-1]
    assert 5.0 <= duration <= 20.0
    assert np.all(np.diff(times) >= 0.01 * duration * (1 - 1e-9))
    assert np.all(positions[1:] >= LIMITS[:, 0]) and np.all(positions[1:] <= LIMITS[:, 1])
    JointSpline(times, positions)  # builds without error
    np.testing.assert_allclose(layout.decode(layout.encode(x)), x, atol=1e-9)


def test_layout_order_is_times_vias_duration_final():
    layout = _layout(2)
    assert layout.size == 2 + 2 * 3 + 1 + 3
    assert layout.names()[:3] == ["t1", "t2", "q1[0]"]
    assert layout.names()[8:] == ["T", "qf[0]", "qf[1]", "qf[2]"]


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_design_vectors_give_a_clear_error(bad):
    layout = _layout(1)
    x = layout.decode(np.zeros(layout.size))
    x[0] = bad
    with pytest.raises(ValueError, match=r"t1 is .* \(must be finite\)"):
        layout.validate(x)
    z = np.zeros(layout.size)
    z[4] = bad
    with pytest.raises(ValueError, match="T is"):
        layout.decode(z)


def test_invalid_physical_vectors_name_the_variable():
    layout = _layout(1)
    x = layout.decode(np.zeros(layout.size))
    late = x.copy()
    late[0] = x[4] * 1.5
    with pytest.raises(ValueError, match="knot times must increase"):
        layout.validate(late)
    outside = x.copy()
    outside[6] = 5.0
    with pytest.raises(ValueError, match=r"qf\[1\] = 5.0 outside"):
        layout.validate(outside)
    with pytest.raises(ValueError, match="expected 8 values"):
        layout.validate(x[:-1])
