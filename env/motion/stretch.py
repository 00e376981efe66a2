"""The least uniform slow-down t -> s t of a timing that keeps every actuator limit on given instants.

Slowed by s (u = 1/s), velocities scale by u, accelerations by u², jerks by u³, and each
torque is a quadratic in u (gravity, then terms in q̇ and in q̈, q̇²: exact for rigid
bodies and viscous friction), fitted from three evaluations; its rate of change is
u (ȧ + ḃ u + ċ u²), with the fit's coefficients differentiated in time over a step of
``RATE_STEP`` of the duration.  A smoothed Coulomb friction is not a polynomial in u, so
the torques themselves are evaluated at the end and have the last word.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

from viapoint.env.motion.timing import PathTiming
from viapoint.env.problem.limits import RATE_STEP, torque_rates

__all__ = ["InverseDynamics", "least_stretch"]

#: Inverse dynamics of states (S, n) each -> torques (S, n).
InverseDynamics = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
def _quadratic_in_u(inverse_dynamics: InverseDynamics, q, qd, qdd) -> tuple[np.ndarray, ...]:
    """a, b, c (S, n) of torque(u) = a + b u + c u² for the states slowed by 1/u."""
    at = [inverse_dynamics(q, qd * u, qdd * u * u) for u in (0.0, 0.5, 1.0)]
    return at[0], 4.0 * at[1] - 3.0 * at[0] - at[2], 2.0 * (at[2] + at[0] - 2.0 * at[1])


def least_stretch(timing: PathTiming, t: np.ndarray, limits: Mapping[str, np.ndarray | None],
                  inverse_dynamics: InverseDynamics | None, refine: bool = True) -> tuple[float, np.ndarray]:
    """The least s >= 1 for which ``timing`` slowed to t -> s t keeps ``limits`` (velocity,
    acceleration, jerk, torque, torque_rate; None or missing: none) at instants t of its own
    time, and the instants it was checked on.  The jerk is read only where the timing bounds
    it (an averaged one).

    With ``refine``, the instants are refined where the slowed timing comes nearest its limits
    (``REFINED`` local peaks, each neighbouring interval cut in ``PIECES``) until s stops
    growing: an averaged timing's jerk and torque rate can change by a few % between instants
    1e-4 s apart where it starts from rest.  s over the union of instants is the largest of s
    over each part, so each round evaluates only its new instants.
    """
    stretch, checked, fresh = _least_stretch_on(timing, t, limits, inverse_dynamics), [t], t
    for _ in range(8 if refine else 0):
        uses = _uses(timing, fresh, stretch, limits, inverse_dynamics)
        peaks = np.flatnonzero((uses >= np.roll(uses, 1)) & (uses >= np.roll(uses, -1)))
        peaks = peaks[np.argsort(uses[peaks])[::-1][:REFINED]]
        fresh = np.unique(np.concatenate([np.linspace(fresh[max(i - 1, 0)], fresh[min(i + 1, len(fresh) - 1)],
                                                      2 * PIECES + 1) for i in peaks]))
        checked.append(fresh)
        again = _least_stretch_on(timing, fresh, limits, inverse_dynamics)
        if again <= stretch * (1.0 + 1e-9):
            stretch = max(again, stretch)
            break
        stretch = again
    return float(stretch), np.unique(np.concatenate(checked))


#: Local peaks of a limit's use refined per round, and pieces each neighbouring interval is cut in.
REFINED, PIECES = 32, 32


def _uses(timing: PathTiming, t: np.ndarray, s: float, limits: Mapping[str, np.ndarray | None],
          inverse_dynamics: InverseDynamics | None) -> np.ndarray:
    """(S,) the largest |value| / limit over joints and limited quantities of ``timing`` slowed by s."""
    q, qd, qdd, qddd = timing.state(t, jerk=True)
    values = {"velocity": qd / s, "acceleration": qdd / s**2}
    if timing.window > 0.0:
        values["jerk"] = qddd / s**3
    torque_at = _slowed_torques(timing, s, inverse_dynamics)
    if limits.get("torque") is not None:
        values["torque"] = inverse_dynamics(q, qd / s, qdd / s**2)
    if limits.get("torque_rate") is not None:
        values["torque_rate"] = torque_rates(torque_at, t, timing.duration) / s
    uses = [np.max(np.abs(value) / limits[name], axis=1) for name, value in values.items()
            if limits.get(name) is not None]
    return np.max(uses, axis=0) if uses else np.zeros(len(t))


def _least_stretch_on(timing: PathTiming, t: np.ndarray, limits: Mapping[str, np.ndarray | None],
                      inverse_dynamics: InverseDynamics | None) -> float:
    """``least_stretch`` on the instants t as they are."""
    q, qd, qdd, qddd = timing.state(t, jerk=True)
    needed = [1.0]
    for name, value, power in (("velocity", qd, 1), ("acceleration", qdd, 2), ("jerk", qddd, 3)):
        limit = limits.get(name)
        if limit is not None and (name != "jerk" or timing.window > 0.0):
            needed.append(np.max(np.abs(value) / limit) ** (1.0 / power))
    low = max(needed)
    torque_limit, rate_limit = limits.get("torque"), limits.get("torque_rate")
    if torque_limit is None and rate_limit is None:
        return float(low)
    assert inverse_dynamics is not None, "a torque or torque-rate limit needs the inverse dynamics"
    a, b, c = _quadratic_in_u(inverse_dynamics, q, qd, qdd)
    if rate_limit is not None:
        step = RATE_STEP * timing.duration
        start = np.minimum(t, timing.duration - step)
        now = _quadratic_in_u(inverse_dynamics, *timing.state(start))
        later = _quadratic_in_u(inverse_dynamics, *timing.state(start + step))
        da, db, dc = ((after - before) / step for after, before in zip(later, now, strict=True))

    def worst(s: float) -> float:
        u, ratios = 1.0 / s, [0.0]
        if torque_limit is not None:
            ratios.append(np.max(np.abs(a + b * u + c * u * u) / torque_limit))
        if rate_limit is not None:
            ratios.append(np.max(np.abs(u * (da + db * u + dc * u * u)) / rate_limit))
        return float(max(ratios))

    if worst(low) > 1.0:
        high = 2.0 * low
        while worst(high) > 1.0:
            high *= 2.0
        while high - low > 1e-9 * high:
            middle = 0.5 * (low + high)
            low, high = (low, middle) if worst(middle) <= 1.0 else (middle, high)
        low = high
    for _ in range(60):
        measured = _measured_worst(timing, t, low, torque_limit, rate_limit, inverse_dynamics)
        if measured <= 1.0 + 1e-9:
            break
        low *= min(np.sqrt(measured), 1.01)
    return float(low)


def _measured_worst(timing: PathTiming, t: np.ndarray, s: float, torque_limit, rate_limit,
                    inverse_dynamics: InverseDynamics) -> float:
    """The largest torque and torque-rate use of ``timing`` slowed by s, from the torques themselves."""
    torque_at = _slowed_torques(timing, s, inverse_dynamics)
    ratios = [0.0]
    if torque_limit is not None:
        ratios.append(np.max(np.abs(torque_at(t)) / torque_limit))
    if rate_limit is not None:
        ratios.append(np.max(np.abs(torque_rates(torque_at, t, timing.duration)) / s / rate_limit))
    return float(max(ratios))


def _slowed_torques(timing: PathTiming, s: float, inverse_dynamics: InverseDynamics):
    """instants (S,) of ``timing``'s own time -> its torques (S, n) once slowed by s."""

    def torque_at(instants: np.ndarray) -> np.ndarray:
        q, qd, qdd = timing.state(instants)
        return inverse_dynamics(q, qd / s, qdd / s**2)

    return torque_at
