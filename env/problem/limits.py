"""The actuator limits a problem applies, and where each comes from.

Per quantity (``QUANTITIES``) the first of: the variant's ``<quantity>_limits``, the
scenario's, the robot's published data (``robot/data/<name>.yaml``, which also writes
the velocity and torque limits into the URDF PyBullet loads), the URDF's own
``<limit velocity=… effort=…>``; else the quantity is unlimited.  Joint position limits
are the URDF's and are not listed here.

The velocity, acceleration and jerk limits are checked on a plan's exact peaks and the torque
and torque-rate limits on the limit check's instants (``verdict``).  The optimisers' penalty
sees the torque rate as the secants of the cost grid's torques (``grid_torque_rates``): the
exact rate's gradient would need the dynamics' second derivatives, the secants' needs only
the torques' adjoint.  A secant is a mean of the rate over its interval, so the penalty sees
a little less than the verdict; a plan pressed on the limit is told so by the verdict.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from viapoint.env.problem.scenario import ScenarioError

__all__ = ["QUANTITIES", "RATE_STEP", "UNITS", "ActuatorLimits", "fastest_rest_to_rest", "grid_torque_rates",
           "piece_peaks", "relative_excess", "resolve_limits", "torque_rates"]

QUANTITIES = ("velocity", "acceleration", "jerk", "torque", "torque_rate")
UNITS = {"velocity": "rad/s", "acceleration": "rad/s^2", "jerk": "rad/s^3", "torque": "N m",
         "torque_rate": "N m/s"}


#: The forward-difference step of a torque rate, as a share of the duration.
RATE_STEP = 1e-7


def torque_rates(torque_at: Callable[[np.ndarray], np.ndarray], t: np.ndarray, duration: float,
                 known: np.ndarray | None = None) -> np.ndarray:
    """dτ/dt (S, n) at instants t (S,) in [0, T] by a forward difference of ``torque_at(t) -> (S, n)``
    over ``RATE_STEP`` T (a backward one at the end): one-sided, so at an instant where the jerk
    jumps it is the rate just after it.  ``known``, the torques at t, saves evaluating them again."""
    step = RATE_STEP * duration
    start = np.minimum(t, duration - step)
    if known is None:
        base = torque_at(start)
    else:
        base = np.array(known, dtype=float)
        moved = start != t  # the instants within a step of the end
        if moved.any():
            base[moved] = torque_at(start[moved])
    return (torque_at(start + step) - base) / step


def fastest_rest_to_rest(distance: np.ndarray, velocity: np.ndarray | None,
                         acceleration: np.ndarray | None) -> float | None:
    """The least time in which joints can each move ``distance`` (n,) from rest to rest with
    |q̇| <= velocity and |q̈| <= acceleration (either None: unlimited): the slowest joint's
    bang-coast-bang (D / v + v / a, or 2 sqrt(D / a) when it never reaches v).  No motion
    between the two configurations is quicker, along whatever path.  None without either limit."""
    if velocity is None and acceleration is None:
        return None
    distance = np.abs(np.asarray(distance, dtype=float))
    if acceleration is None:
        return float(np.max(distance / velocity))
    if velocity is None:
        return float(np.max(2.0 * np.sqrt(distance / acceleration)))
    cruising = distance >= velocity**2 / acceleration
    times = np.where(cruising, distance / velocity + velocity / acceleration, 2.0 * np.sqrt(distance / acceleration))
    return float(np.max(times))


def piece_peaks(coefficients: np.ndarray, times: np.ndarray) -> dict[str, np.ndarray]:
    """Each cubic piece's exact largest |velocity|, |acceleration| and |jerk| per joint,
    (..., P, n) each, from the pieces' coefficients (..., P, 4, n) (``c0 s^3 + c1 s^2 + c2 s + c3``
    on ``s`` in [0, h]) and the knot times (..., P + 1): the velocity is quadratic on a piece (an
    end or its vertex), the acceleration linear (an end), the jerk constant."""
    c0, c1, c2 = (coefficients[..., k, :] for k in range(3))
    h = np.diff(times, axis=-1)[..., None]
    speed = np.maximum(np.abs(c2), np.abs((3.0 * c0 * h + 2.0 * c1) * h + c2))
    vertex = np.divide(-c1, 3.0 * c0, out=np.zeros_like(c1), where=c0 != 0.0)
    inside = (c0 != 0.0) & (vertex > 0.0) & (vertex < h)
    speed = np.where(inside, np.maximum(speed, np.abs((3.0 * c0 * vertex + 2.0 * c1) * vertex + c2)), speed)
    acceleration = np.maximum(np.abs(2.0 * c1), np.abs(6.0 * c0 * h + 2.0 * c1))
    return {"velocity": speed, "acceleration": acceleration, "jerk": np.abs(6.0 * c0)}


def grid_torque_rates(torque: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The secant rates (..., N - 1, n) of torques (..., N, n) sampled at instants t (..., N)."""
    return np.diff(torque, axis=-2) / np.diff(t, axis=-1)[..., None]


def relative_excess(peaks: np.ndarray, limit: np.ndarray) -> np.ndarray:
    """How far peaks exceed a limit, as a share of it (0 within it)."""
    return np.maximum(peaks - limit, 0.0) / limit


@dataclass(frozen=True)
class ActuatorLimits:
    """Symmetric limits per planned joint (``values[q]``: (n,) or None) and their ``sources``."""

    values: dict[str, np.ndarray | None]
    sources: dict[str, str | None]

    def __getitem__(self, quantity: str) -> np.ndarray | None:
        return self.values[quantity]

    def applied(self) -> list[str]:
        """The limited quantities, in ``QUANTITIES`` order."""
        return [q for q in QUANTITIES if self.values[q] is not None]

    def replaced(self, quantity: str, values: np.ndarray | None, source: str) -> ActuatorLimits:
        """These limits with ``quantity``'s replaced by ``values`` from ``source`` (None: left as they are)."""
        if values is None:
            return self
        return ActuatorLimits({**self.values, quantity: np.asarray(values, dtype=float)},
                              {**self.sources, quantity: source})

    def as_dict(self) -> dict:
        """Per quantity: the values, their unit and source (``None`` for an unlimited one)."""
        return {q: None if self.values[q] is None else
                {"values": self.values[q].tolist(), "unit": UNITS[q], "source": self.sources[q]}
                for q in QUANTITIES}


def resolve_limits(dof: int, variant_name: str | None, variant, scenario, published: dict, published_source: str,
                   urdf_limits: dict, urdf_name: str) -> ActuatorLimits:
    """The limits a problem applies (see the module docstring).

    Args:
        dof: The number of planned joints.
        variant_name, variant: The chosen variant (None: none) and its name, for the sources.
        scenario: The scenario.
        published: The robot data file's limits (``RobotSpec.published_limits``) and
            ``published_source`` what they come from.
        urdf_limits: The URDF's ``velocity`` and ``torque`` (None where it has none) and
            ``urdf_name`` its file.

    Raises:
        ScenarioError: If a given list does not have one entry per joint.
    """
    values, sources = {}, {}
    for quantity in QUANTITIES:
        field = f"{quantity}_limits"
        candidates = (
            (getattr(variant, field, None), f"scenario: variants.{variant_name}.{field}"),
            (getattr(scenario, field), f"scenario: {field}"),
            (published.get(quantity), f"robot data: {published_source}"),
            (urdf_limits.get(quantity), f"URDF: {urdf_name}"),
        )
        value, source = next(((v, s) for v, s in candidates if v is not None), (None, None))
        if value is not None and len(value) != dof:
            raise ScenarioError(f"{source.split(': ', 1)[1]}: needs {dof} entries (one per joint), "
                                     f"got {len(value)}")
        values[quantity] = None if value is None else np.asarray(value, dtype=float)
        sources[quantity] = source
    return ActuatorLimits(values, sources)
