"""The exact gradient of the cost of one design vector, in reverse mode.

The cost reads a handful of things from an evaluated candidate: the duration, the
torques and velocities on the cost grid (power, torque and torque-rate limits), the refined minimum distance per
obstacle (three fine-grid rows each), the end-effector position at T, and the
extremes that set the limit excesses.  Their adjoints are formed here in numpy,
pulled back through the samples' dynamics, distances and kinematics, then
through the clamped spline's construction onto the knots (the design vector's
own entries) by ``core.adjoint.trajectory_vjp`` (compiled).

The cost is piecewise smooth: where the closest sample, capsule or face changes,
or a limit starts to be exceeded, this is the gradient of the active piece (what
a one-sided difference sees from inside it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from viapoint.env.core.evaluator import TrajectoryEvaluator, unit_grid
from viapoint.env.core.structures import KnotAdjoint, Seeds, Spline
from viapoint.env.problem.criteria import LIMIT_PENALTY
from viapoint.env.problem.evaluation import BatchEvaluation
from viapoint.env.problem.layout import DesignLayout
from viapoint.env.problem.limits import ActuatorLimits, grid_torque_rates, relative_excess

__all__ = ["CostTerms", "clearance_gradients", "design_gradient"]


@dataclass(frozen=True)
class CostTerms:
    """What the cost's adjoint reads of a problem besides the evaluated batch."""

    evaluator: TrajectoryEvaluator
    layout: DesignLayout
    start: np.ndarray  # (n,) the start configuration
    limits: np.ndarray  # (n, 2) joint limits
    limits_applied: ActuatorLimits  # velocity, acceleration, jerk, torque and torque-rate limits
    safety_distance: float
    goal_rotation: np.ndarray | None = None  # (3, 3) the tool frame's goal, or a position goal
    orientation_weight: float = 0.0  # m^2 per unit of the orientation term in f4


def _obstacle_rows(distances: np.ndarray, weights: np.ndarray) -> tuple[list, list, list]:
    """Fine-grid rows, obstacles and adjoints of the refined minima (``core.reductions.refined_minimum``)
    given each minimum's adjoint ``weights`` (K,)."""
    rows, obstacles, bars = [], [], []
    count = distances.shape[0]
    for k, weight in enumerate(weights):
        if weight == 0.0:
            continue
        column = distances[:, k]
        index = int(np.argmin(column))
        shares = [(index, 1.0)]
        if 0 < index < count - 1:
            left, mid, right = column[index - 1], column[index], column[index + 1]
            curvature = left - 2.0 * mid + right
            if curvature > 0.0 and np.isfinite(curvature):
                delta = right - left
                ratio = delta**2 / (8.0 * curvature**2)
                shares = [(index - 1, delta / (4.0 * curvature) + ratio), (index, 1.0 - 2.0 * ratio),
                          (index + 1, -delta / (4.0 * curvature) + ratio)]
        for row, share in shares:
            rows.append(row)
            obstacles.append(k)
            bars.append(weight * share)
    return rows, obstacles, bars


def _obstacle_slope(clearances: np.ndarray, safety: float) -> np.ndarray:
    """d f1 / d d_k (see ``criteria.obstacle_criterion``)."""
    far = -2.0 / np.maximum(clearances, safety) ** 3
    return np.where(clearances >= safety, far, -2.0 / safety**3)


def _joint_range_bar(coefficients, times, positions, excess, lo, hi, coefficient_bar, position_bar) -> None:
    """Adjoint of the joint-limit penalty, onto the extreme that sets each joint's excess."""
    for i in np.flatnonzero(excess > 0):
        gain = 2.0 * LIMIT_PENALTY * excess[i]
        candidates = [(positions[j, i], j, None) for j in range(len(times))]
        for j in range(len(times) - 1):
            c0, c1, c2, c3 = coefficients[j, :, i]
            roots = np.roots([3.0 * c0, 2.0 * c1, c2]) if abs(c0) > 1e-300 or c1 != 0.0 else []
            for s in np.real(roots[np.isreal(roots)]) if len(roots) else []:
                if 0.0 < s < times[j + 1] - times[j]:
                    candidates.append((((c0 * s + c1) * s + c2) * s + c3, j, s))
        high = max(candidates, key=lambda c: c[0])
        low = min(candidates, key=lambda c: c[0])
        _, j, s, sign = (*high, 1.0) if high[0] - hi[i] >= lo[i] - low[0] else (*low, -1.0)
        if s is None:
            position_bar[j, i] += sign * gain
        else:
            coefficient_bar[j, :, i] += sign * gain * np.array([s**3, s**2, s, 1.0])


def _speed_bar(coefficients, times, excess, limit, coefficient_bar, time_bar) -> None:
    """Adjoint of the velocity-limit penalty, onto the fastest point of each joint (``summarize``)."""
    for i in np.flatnonzero(excess > 0):
        gain = 2.0 * LIMIT_PENALTY * excess[i] / limit[i]
        best = (-1.0, 0, 0.0, False)
        for j in range(len(times) - 1):
            c0, c1, c2 = coefficients[j, :3, i]
            h = times[j + 1] - times[j]
            points = [(0.0, False), (h, True)]
            if c0 != 0.0 and 0.0 < -c1 / (3.0 * c0) < h:
                points.append((-c1 / (3.0 * c0), False))
            for s, at_end in points:
                speed = abs((3.0 * c0 * s + 2.0 * c1) * s + c2)
                if speed > best[0]:
                    best = (speed, j, s, at_end)
        _, j, s, at_end = best
        c0, c1, c2 = coefficients[j, :3, i]
        sign = np.sign((3.0 * c0 * s + 2.0 * c1) * s + c2) * gain
        coefficient_bar[j, :3, i] += sign * np.array([3.0 * s**2, 2.0 * s, 1.0])
        if at_end:  # the end moves with the segment's length
            slope = sign * (6.0 * c0 * s + 2.0 * c1)
            time_bar[j + 1] += slope
            time_bar[j] -= slope


def _acceleration_bar(coefficients, times, excess, limit, coefficient_bar, time_bar) -> None:
    """Adjoint of the acceleration-limit penalty, onto the end of the piece where each joint's
    |acceleration| peaks (it is linear on each piece: 2 c1 at its start, 6 c0 h + 2 c1 at its end)."""
    h = np.diff(times)
    for i in np.flatnonzero(excess > 0):
        gain = 2.0 * LIMIT_PENALTY * excess[i] / limit[i]
        c0, c1 = coefficients[:, 0, i], coefficients[:, 1, i]
        ends = np.stack([2.0 * c1, 6.0 * c0 * h + 2.0 * c1])  # (2, pieces)
        at_end, j = np.unravel_index(np.argmax(np.abs(ends)), ends.shape)
        sign = np.sign(ends[at_end, j]) * gain
        coefficient_bar[j, 1, i] += 2.0 * sign
        if at_end:
            coefficient_bar[j, 0, i] += 6.0 * h[j] * sign
            time_bar[j + 1] += 6.0 * c0[j] * sign
            time_bar[j] -= 6.0 * c0[j] * sign


def _jerk_bar(coefficients, excess, limit, coefficient_bar) -> None:
    """Adjoint of the jerk-limit penalty, onto the piece of each joint's largest |jerk| = 6 |c0|."""
    for i in np.flatnonzero(excess > 0):
        j = int(np.argmax(np.abs(coefficients[:, 0, i])))
        coefficient_bar[j, 0, i] += 6.0 * np.sign(coefficients[j, 0, i]) * 2.0 * LIMIT_PENALTY * excess[i] / limit[i]


def _power_bar(raw, duration: float, power_criterion: float, c_power: float, tau_bar, qd_bar) -> float:
    """Add the power term's torque and velocity adjoints (trapezoid rule on the cost grid, as
    ``core.reductions.summarize``); returns its adjoint of T (the instants scale with it)."""
    samples = raw.q.shape[1]
    spacing = np.diff(unit_grid(samples)) * duration
    trapezoid = np.zeros(samples)
    trapezoid[1:] += 0.5 * spacing
    trapezoid[:-1] += 0.5 * spacing
    torque, velocity = raw.torque[0], raw.qd[0]
    power = torque * velocity
    tau_bar += c_power * 2.0 * trapezoid[:, None] * power * velocity
    qd_bar += c_power * 2.0 * trapezoid[:, None] * power * torque
    return c_power * power_criterion / duration


def _torque_limit_bar(torque: np.ndarray, limit: np.ndarray, tau_bar: np.ndarray) -> None:
    """Add the torque-limit penalty's adjoint at each joint's largest sampled |torque|."""
    peaks = np.abs(torque)
    excess = relative_excess(peaks.max(axis=0), limit)
    for i in np.flatnonzero(excess > 0):
        s = int(np.argmax(peaks[:, i]))
        tau_bar[s, i] += 2.0 * LIMIT_PENALTY * excess[i] / limit[i] * np.sign(torque[s, i])


def _torque_rate_bar(torque: np.ndarray, t: np.ndarray, limit: np.ndarray, tau_bar: np.ndarray) -> float:
    """Add the torque-rate penalty's adjoint at each joint's steepest cost-grid secant
    (``limits.grid_torque_rates``) onto its two torques; returns its adjoint of T (the
    secants' intervals scale with it: d r / d T = -r / T)."""
    secants = grid_torque_rates(torque, t)
    excess = relative_excess(np.abs(secants).max(axis=0), limit)
    duration_bar = 0.0
    for i in np.flatnonzero(excess > 0):
        k = int(np.argmax(np.abs(secants[:, i])))
        slope = 2.0 * LIMIT_PENALTY * excess[i] / limit[i] * np.sign(secants[k, i])
        tau_bar[k + 1, i] += slope / (t[k + 1] - t[k])
        tau_bar[k, i] -= slope / (t[k + 1] - t[k])
        duration_bar -= slope * secants[k, i] / t[-1]
    return duration_bar


def design_gradient(terms: CostTerms, batch: BatchEvaluation, coefficients: np.ndarray, goal: np.ndarray,
                    centres: np.ndarray, rotations: np.ndarray | None = None) -> np.ndarray:
    """Gradient of candidate 0 of ``batch`` (an evaluation of one design with scale
    ``coefficients`` (4,), ``goal`` (3,) and obstacle ``centres`` (K, 3) and ``rotations``
    (K, 3, 3; default: as built)) with respect to its
    evaluated design vector ``batch.x[0]`` (after any on-goal projection)."""
    raw, evaluator = batch.raw, terms.evaluator
    times, positions = (a[0] for a in terms.layout.knots_batch(batch.x[:1], terms.start))
    coefficients_0 = raw.coefficients[0]
    c_obstacle, c_time, c_power, c_position = np.ravel(coefficients)
    samples, n = raw.q.shape[1], terms.start.shape[0]
    duration = times[-1]
    summary = evaluator.summarize(batch.take([0]).raw, times[None], positions[None])
    clearances, lowest, highest = (value[0] for value in (summary.clearances, summary.lowest, summary.highest))
    knot = KnotAdjoint(np.zeros_like(coefficients_0), np.zeros_like(times), np.zeros_like(positions))
    tau_bar, qd_bar = np.zeros((samples, n)), np.zeros((samples, n))
    knot.times[-1] += c_time * 2.0 * duration
    if c_power:
        knot.times[-1] += _power_bar(raw, duration, batch.criteria["power"][0], c_power, tau_bar, qd_bar)
    if terms.limits_applied["torque"] is not None:
        _torque_limit_bar(raw.torque[0], terms.limits_applied["torque"], tau_bar)
    if terms.limits_applied["torque_rate"] is not None:
        knot.times[-1] += _torque_rate_bar(raw.torque[0], raw.t[0], terms.limits_applied["torque_rate"], tau_bar)
    rows, row_obstacle, row_weight = [], [], []
    if c_obstacle and len(evaluator.obstacles.kind):
        slopes = c_obstacle * _obstacle_slope(clearances, terms.safety_distance)
        rows, row_obstacle, row_weight = _obstacle_rows(raw.distances[0], slopes)
    if c_position:
        error, moment = raw.end_effector[0] - goal, np.zeros(3)
        if terms.goal_rotation is not None:  # d(3 - tr(G^T R))/d(omega) = vee(M - M^T), M = R G^T
            tool = evaluator.tool_rotations(positions[-1][None])[0] @ terms.goal_rotation.T
            moment = c_position * terms.orientation_weight * np.array(
                [tool[2, 1] - tool[1, 2], tool[0, 2] - tool[2, 0], tool[1, 0] - tool[0, 1]])
        knot.positions[-1] += evaluator.tool_vjp(positions[-1], c_position * 2.0 * error, moment)
    lo, hi = terms.limits[:, 0], terms.limits[:, 1]
    joint_excess = np.maximum(np.maximum(highest - hi, lo - lowest), 0.0)
    if joint_excess.any():
        _joint_range_bar(coefficients_0, times, positions, joint_excess, lo, hi, knot.coefficients, knot.positions)
    limit = terms.limits_applied
    excess = {name: relative_excess(peak[0], limit[name]) for name, peak in (
        ("velocity", summary.top_speed), ("acceleration", summary.top_acceleration), ("jerk", summary.top_jerk))
        if limit[name] is not None}
    if "velocity" in excess:
        _speed_bar(coefficients_0, times, excess["velocity"], limit["velocity"], knot.coefficients, knot.times)
    if "acceleration" in excess:
        _acceleration_bar(coefficients_0, times, excess["acceleration"], limit["acceleration"], knot.coefficients,
                          knot.times)
    if "jerk" in excess:
        _jerk_bar(coefficients_0, excess["jerk"], limit["jerk"], knot.coefficients)
    fine = raw.distances.shape[1]
    seeds = Seeds(tau_bar, qd_bar, np.asarray(rows, dtype=float) / (fine - 1), np.asarray(row_obstacle, dtype=np.int64),
                  np.asarray(row_weight, dtype=float))
    spline = Spline(np.ascontiguousarray(times), np.ascontiguousarray(positions), np.ascontiguousarray(coefficients_0))
    evaluator.trajectory_vjp(spline, seeds, knot, centres, rotations)
    return terms.layout.join(knot.times[1:-1], knot.positions[1:-1], knot.times[-1], knot.positions[-1])


def clearance_gradients(terms: CostTerms, batch: BatchEvaluation, obstacles: list[int], centres: np.ndarray,
                        rotations: np.ndarray | None = None) -> np.ndarray:
    """(len(obstacles), D): the gradient of each listed obstacle's clearance d_k (its refined
    minimum distance, as f1 reads it) of candidate 0 of ``batch`` with respect to its evaluated
    design vector, one adjoint sweep each (``design_gradient``'s obstacle rows alone, unweighted)."""
    raw, evaluator = batch.raw, terms.evaluator
    times, positions = (a[0] for a in terms.layout.knots_batch(batch.x[:1], terms.start))
    spline = Spline(np.ascontiguousarray(times), np.ascontiguousarray(positions),
                    np.ascontiguousarray(raw.coefficients[0]))
    samples, n = raw.q.shape[1], terms.start.shape[0]
    fine, count = raw.distances.shape[1], raw.distances.shape[2]
    gradients = []
    for k in obstacles:
        rows, row_obstacle, row_weight = _obstacle_rows(raw.distances[0], np.eye(count)[k])
        knot = KnotAdjoint(np.zeros_like(raw.coefficients[0]), np.zeros_like(times), np.zeros_like(positions))
        seeds = Seeds(np.zeros((samples, n)), np.zeros((samples, n)), np.asarray(rows, dtype=float) / (fine - 1),
                      np.asarray(row_obstacle, dtype=np.int64), np.asarray(row_weight, dtype=float))
        evaluator.trajectory_vjp(spline, seeds, knot, centres, rotations)
        gradients.append(terms.layout.join(knot.times[1:-1], knot.positions[1:-1], knot.times[-1], knot.positions[-1]))
    return np.array(gradients, dtype=float).reshape(len(obstacles), -1)
