"""The criteria and penalties as pure functions, against hand calculations."""

from __future__ import annotations

import numpy as np
import pytest

from viapoint.env.problem.criteria import (
    Scaling,
    energy,
    limit_excess,
    obstacle_criterion,
    power_criterion,
    validate_weights,
)


def test_obstacle_criterion_is_inverse_square_away_from_obstacles():
    assert obstacle_criterion(np.array([0.5, 0.25]), 0.01) == pytest.approx(4.0 + 16.0)


def test_obstacle_criterion_stays_finite_continuous_and_grows_with_penetration():
    s = 0.01
    d = np.linspace(-0.2, 0.05, 2001)
    values = np.array([obstacle_criterion(np.array([v]), s) for v in d])
    assert np.all(np.isfinite(values))
    assert np.all(np.diff(values) < 0)  # strictly larger the deeper the penetration
    at = obstacle_criterion(np.array([s]), s)
    assert obstacle_criterion(np.array([s - 1e-9]), s) == pytest.approx(at, rel=1e-6)
    assert obstacle_criterion(np.array([s + 1e-9]), s) == pytest.approx(at, rel=1e-6)
    assert np.isfinite(obstacle_criterion(np.array([-1e6]), s))


def test_power_and_energy_by_trapezoid():
    t = np.linspace(0.0, 2.0, 5)
    torque = np.column_stack([np.full(5, 2.0), np.full(5, -1.0)])
    qd = np.column_stack([t, t])  # power: 2t and -t
    assert power_criterion(t, torque, qd) == pytest.approx(np.trapezoid(5 * t**2, t))
    assert energy(t, torque, qd) == pytest.approx(np.trapezoid(3 * t, t))


def test_limit_excess_is_largest_overshoot_per_joint():
    values = np.array([[0.0, 1.2], [1.5, -2.0], [-1.1, 0.0]])
    excess = limit_excess(values, np.array([-1.0, -1.5]), np.array([1.0, 1.5]))
    np.testing.assert_allclose(excess, [0.5, 0.5])
    assert np.all(limit_excess(values * 0, -np.ones(2), np.ones(2)) == 0)


def test_scaling_coefficients_and_switched_off_criteria():
    scaling = Scaling(
        validate_weights({"obstacle": 2, "time": 1, "power": 0}),
        {"obstacle": 100.0, "time": 4.0, "power": 10.0, "position": 1e-6},
    )
    scaled = scaling.scaled({"obstacle": 50.0, "time": 8.0, "power": 1e30, "position": 1.0})
    assert scaled == {"obstacle": 1.0, "time": 2.0, "power": 0.0, "position": 0.0}


@pytest.mark.parametrize(
    ("weights", "message"),
    [({"speed": 1}, "unknown criterion 'speed'"), ({"time": -1}, "weights.time"),
     ({"power": float("nan")}, "weights.power")],
)
def test_bad_weights_are_named(weights, message):
    with pytest.raises(ValueError, match=message):
        validate_weights(weights)
