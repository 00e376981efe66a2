"""Per-candidate reductions of an evaluated batch: what the criteria and metrics read."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from viapoint.env.core.structures import LEAF, Splines

__all__ = ["Summary", "refined_minimum", "summarize"]


class Summary(NamedTuple):
    """What ``summarize`` returns, one row per candidate."""

    clearances: np.ndarray  # (B, K) refined minimum distance per obstacle (the d_k of f1)
    clearance: np.ndarray  # (B,) plain minimum over samples and obstacles (nan without obstacles)
    power_sq: np.ndarray  # (B,) trapezoid integral of sum_i (u_i qd_i)^2 (f3)
    energy: np.ndarray  # (B,) trapezoid integral of sum_i |u_i qd_i|
    peak_power: np.ndarray  # (B,) largest sum_i |u_i qd_i|
    peak_torque: np.ndarray  # (B, n) largest |u_i| on the samples
    lowest: np.ndarray  # (B, n) exact joint range over the spline
    highest: np.ndarray  # (B, n)
    top_speed: np.ndarray  # (B, n) exact largest |qd_i| over the spline
    top_acceleration: np.ndarray  # (B, n) exact largest |qdd_i| (linear on each piece: at its ends)
    top_jerk: np.ndarray  # (B, n) exact largest |qddd_i| (constant on each piece)


@njit(**LEAF)
def refined_minimum(column):
    """Vertex of the parabola through the smallest sample and its neighbours (never above it)."""
    rows = column.shape[0]
    index = 0
    for row in range(1, rows):
        if column[row] < column[index]:
            index = row
    lowest = column[index]
    if 0 < index < rows - 1:
        left, right = column[index - 1], column[index + 1]
        curvature = left - 2.0 * lowest + right
        if curvature > 0.0 and math.isfinite(curvature):
            return min(lowest - (right - left) ** 2 / (8.0 * curvature), lowest)
    return lowest


@njit(**LEAF)
def _power(t, torque, qd, out, b):
    """Candidate b's power integrals and sampled peaks."""
    peak_torque, peak_power = out.peak_torque[b], out.peak_power
    power_sq, energy = out.power_sq, out.energy
    previous_sq, previous_abs = 0.0, 0.0
    for s in range(torque.shape[0]):
        total_sq, total_abs = 0.0, 0.0
        for i in range(torque.shape[1]):
            power = torque[s, i] * qd[s, i]
            total_sq += power * power
            total_abs += abs(power)
            peak_torque[i] = max(peak_torque[i], abs(torque[s, i]))
        peak_power[b] = max(peak_power[b], total_abs)
        if s:
            dt = t[s] - t[s - 1]
            power_sq[b] += 0.5 * dt * (total_sq + previous_sq)
            energy[b] += 0.5 * dt * (total_abs + previous_abs)
        previous_sq, previous_abs = total_sq, total_abs


@njit(**LEAF)
def _extremes(times, positions, coefficients, i, out, b):
    """Joint i's exact range, top speed, acceleration and jerk over candidate b's spline."""
    lowest, highest, top_speed = positions[0, i], positions[0, i], out.top_speed[b]
    top_acceleration, top_jerk = out.top_acceleration[b], out.top_jerk[b]
    for j in range(coefficients.shape[0]):
        c0, c1, c2, c3 = coefficients[j, 0, i], coefficients[j, 1, i], coefficients[j, 2, i], coefficients[j, 3, i]
        h = times[j + 1] - times[j]
        end = positions[j + 1, i]
        lowest, highest = min(lowest, end), max(highest, end)
        # extremes of the cubic where its derivative 3 c0 s^2 + 2 c1 s + c2 vanishes inside
        a, bq = 3.0 * c0, 2.0 * c1
        if abs(a) > 1e-300:
            disc = bq * bq - 4.0 * a * c2
            if disc >= 0.0:
                root = math.sqrt(disc)
                for s in ((-bq - root) / (2.0 * a), (-bq + root) / (2.0 * a)):
                    if 0.0 < s < h:
                        value = ((c0 * s + c1) * s + c2) * s + c3
                        lowest, highest = min(lowest, value), max(highest, value)
        elif bq != 0.0:
            s = -c2 / bq
            if 0.0 < s < h:
                value = (c1 * s + c2) * s + c3
                lowest, highest = min(lowest, value), max(highest, value)
        # the velocity is quadratic: its largest |value| is at an end or at its vertex
        speed = max(abs(c2), abs((3.0 * c0 * h + 2.0 * c1) * h + c2))
        if c0 != 0.0:
            s = -c1 / (3.0 * c0)
            if 0.0 < s < h:
                speed = max(speed, abs((3.0 * c0 * s + 2.0 * c1) * s + c2))
        top_speed[i] = max(top_speed[i], speed)
        top_acceleration[i] = max(top_acceleration[i], abs(2.0 * c1), abs(6.0 * c0 * h + 2.0 * c1))
        top_jerk[i] = max(top_jerk[i], abs(6.0 * c0))
    out.lowest[b, i], out.highest[b, i] = lowest, highest


@njit(cache=True, nogil=True)
def summarize(splines, t, torque, qd, distances):
    """Per-candidate reductions (``Summary``) of a batch: its splines, the cost grid's instants
    t (B, N), torques and velocities (B, N, n) and the fine grid's distances (B, F, K)."""
    splines = Splines(*splines)
    batch, _, n = torque.shape
    obstacles = distances.shape[2]
    out = Summary(np.empty((batch, obstacles)), np.full(batch, np.nan), np.zeros(batch), np.zeros(batch),
                  np.zeros(batch), np.zeros((batch, n)), np.empty((batch, n)),
                  np.empty((batch, n)), np.zeros((batch, n)), np.zeros((batch, n)), np.zeros((batch, n)))
    for b in range(batch):
        for k in range(obstacles):
            out.clearances[b, k] = refined_minimum(distances[b, :, k])
            smallest = np.min(distances[b, :, k])
            if k == 0 or smallest < out.clearance[b]:
                out.clearance[b] = smallest
        _power(t[b], torque[b], qd[b], out, b)
        for i in range(n):
            _extremes(splines.times[b], splines.positions[b], splines.coefficients[b], i, out, b)
    return out
