"""One compiled call evaluates a whole batch of trajectories.

For each candidate it walks the fine sample grid of its clamped spline once and,
at every cost-grid sample, computes the link frames, the capsule-to-obstacle
distances and the recursive Newton–Euler torques; distances between cost
samples are computed only where they can matter.  The same physics in numpy
(``robot.model``) and PyBullet itself are what the tests hold it against.

The kernels release the GIL (``nogil``): a job's progress reporter and its
time-limit watchdog keep running while a long batch is evaluated.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from viapoint.env.core.distance import distances
from viapoint.env.core.dynamics import rnea
from viapoint.env.core.kinematics import frames, link_point
from viapoint.env.core.spline import reach_speed, segment_of, spline_state
from viapoint.env.core.structures import (
    LEAF,
    Grid,
    Model,
    Obstacles,
    Refinement,
    Spline,
    Splines,
    new_data,
    reset_guesses,
)

__all__ = ["Samples", "evaluate_trajectories", "refine_clearance"]


class Samples(NamedTuple):
    """What ``evaluate_trajectories`` returns for B candidates."""

    q: np.ndarray  # (B, N, n) on the cost grid
    qd: np.ndarray
    qdd: np.ndarray
    torque: np.ndarray
    distances: np.ndarray  # (B, F, K) on the fine grid, inf where not computed
    end_effector: np.ndarray  # (B, 3) at t = T


@njit(**LEAF)
def _distances_at(model, obstacles, poses, data, q, out):
    frames(model, data, q)
    distances(model, obstacles, poses, data, out)


@njit(**LEAF)
def _walk(model, obstacles, poses, spline, grid, data, q_fine, rates, out, b):
    """Candidate b's fine grid of positions into q_fine, and on its cost grid the motion, the
    torques and the distances into ``out`` (a ``Samples``); rates (2, n) is scratch."""
    times, segments = spline.times, spline.coefficients.shape[0]
    samples, stride = grid.samples, grid.stride
    q_out, qd_out, qdd_out, torque, distance_rows = out.q[b], out.qd[b], out.qdd[b], out.torque[b], out.distances[b]
    fine = (samples - 1) * stride + 1
    n, obstacles_count = q_fine.shape[1], obstacles.kind.shape[0]
    qd, qdd = rates[0], rates[1]
    duration = times[segments]
    segment = 0
    for row in range(fine):
        t = duration * row / (fine - 1)
        segment = segment_of(times, t, segment)
        spline_state(spline, t, segment, q_fine[row], qd, qdd)
        if row % stride:
            continue
        k = row // stride
        frames(model, data, q_fine[row])
        if obstacles_count:
            distances(model, obstacles, poses, data, distance_rows[row])
        rnea(model, data, qd, qdd, torque[k])
        for i in range(n):
            q_out[k, i] = q_fine[row, i]
            qd_out[k, i] = qd[i]
            qdd_out[k, i] = qdd[i]
        if row == fine - 1:
            link_point(data, model.ee_link, model.ee_offset, out.end_effector[b])


@njit(**LEAF)
def _fill_between(model, obstacles, poses, data, q_fine, stride, column, best, done):
    """Fill the fine rows of ``column`` (F, K) between cost samples that could be closer to some
    obstacle than the closest found so far; ``done`` (F,) says which rows are computed."""
    fine, obstacles_count = column.shape
    reach = model.reach
    for k in range(obstacles_count):
        best[k] = np.inf
        for row in range(0, fine, stride):
            best[k] = min(best[k], column[row, k])
    for row in range(fine):
        done[row] = row % stride == 0
    for row in range(fine):
        if done[row]:
            continue
        left = row - row % stride
        right = left + stride
        move_left, move_right = 0.0, 0.0
        for i in range(q_fine.shape[1]):
            move_left += reach[i] * abs(q_fine[row, i] - q_fine[left, i])
            move_right += reach[i] * abs(q_fine[row, i] - q_fine[right, i])
        wanted = False
        for k in range(obstacles_count):
            if max(column[left, k] - move_left, column[right, k] - move_right) < best[k]:
                wanted = True
        if wanted:
            _distances_at(model, obstacles, poses, data, q_fine[row], column[row])
            done[row] = True
            for k in range(obstacles_count):
                best[k] = min(best[k], column[row, k])


@njit(**LEAF)
def _neighbours(model, obstacles, poses, data, q_fine, column, done):
    """The rows beside each obstacle's minimum computed too, so that its refinement is exact."""
    fine, obstacles_count = column.shape
    for k in range(obstacles_count):
        lowest = 0
        for row in range(fine):
            if column[row, k] < column[lowest, k]:
                lowest = row
        for row in (lowest - 1, lowest + 1):
            if 0 <= row < fine and not done[row]:
                _distances_at(model, obstacles, poses, data, q_fine[row], column[row])
                done[row] = True


@njit(cache=True, nogil=True)
def evaluate_trajectories(model, obstacles, poses, splines, grid):
    """Sample, kinematics, distances and dynamics of a batch of splines.

    Distances are wanted on a grid ``grid.stride`` times finer than the cost grid,
    but only where they can matter: a fine sample between cost samples i and i + 1
    is computed only if the robot could be closer to some obstacle there than the
    closest distance found so far.  No point of the robot moves more than
    ``sum_j reach_j |q_j(f) - q_j(i)|`` from its place at sample i, so the distance
    at f is at least ``d_i`` minus that (and likewise from i + 1).  Rows skipped
    are ``inf``; the minimum of every obstacle column and its two neighbours are
    always computed, so they equal those of the full fine grid.

    Args:
        model, obstacles: The robot and the obstacles' shapes.
        poses: (B, K, 4, 3) obstacle poses per candidate (``structures.Obstacles``).
        splines: The B candidates' knots and coefficients.
        grid: The cost grid N (both ends) and the distance grid's refinement.

    Returns:
        ``Samples``: the motion and torques on the cost grid, the fine grid's distances,
        the end effector at T.
    """
    model, obstacles, splines, grid = Model(*model), Obstacles(*obstacles), Splines(*splines), Grid(*grid)
    batch, _, _, n = splines.coefficients.shape
    samples, stride = grid.samples, grid.stride
    fine = (samples - 1) * stride + 1
    obstacles_count = obstacles.kind.shape[0]
    out = Samples(np.empty((batch, samples, n)), np.empty((batch, samples, n)), np.empty((batch, samples, n)),
                  np.empty((batch, samples, n)), np.full((batch, fine, obstacles_count), np.inf),
                  np.empty((batch, 3)))
    data = new_data(model, obstacles_count)
    q_fine, rates = np.empty((fine, n)), np.empty((2, n))
    best, done = np.empty(obstacles_count), np.zeros(fine, dtype=np.bool_)
    for b in range(batch):
        spline = Spline(splines.times[b], splines.positions[b], splines.coefficients[b])
        reset_guesses(data)
        _walk(model, obstacles, poses[b], spline, grid, data, q_fine, rates, out, b)
        if obstacles_count == 0 or stride == 1:
            continue
        _fill_between(model, obstacles, poses[b], data, q_fine, stride, out.distances[b], best, done)
        _neighbours(model, obstacles, poses[b], data, q_fine, out.distances[b], done)
    return out


@njit(**LEAF)
def _position(spline, t, q, scratch):
    spline_state(spline, t, segment_of(spline.times, t, 0), q, scratch[0], scratch[1])


@njit(**LEAF)
def _refine_candidate(model, obstacles, poses, spline, refinement, b, data, joints, row_distances, out):
    """``refine_clearance`` of candidate b into out (K,); joints (5, n) and row_distances (K,)
    are scratch."""
    known, reach = refinement.known[b], model.reach
    rows, obstacles_count = known.shape
    n, factor, below = reach.shape[0], refinement.factor, refinement.below
    dense = (rows - 1) * factor + 1
    q_left, q_right, q, scratch = joints[0], joints[1], joints[2], joints[3:]
    duration = spline.times[spline.coefficients.shape[0]]
    for k in range(obstacles_count):  # np.min of the column (nan if any is), without allocating
        out[k] = known[0, k]
        for row in range(1, rows):
            if known[row, k] < out[k] or math.isnan(known[row, k]):
                out[k] = known[row, k]
            if math.isnan(out[k]):
                break
    left = 0
    _position(spline, 0.0, q_left, scratch)
    while left < rows - 1:
        right = left + 1
        while not math.isfinite(known[right, 0]):
            right += 1
        _position(spline, duration * right / (rows - 1), q_right, scratch)
        t_left, t_right = duration * left / (rows - 1), duration * right / (rows - 1)
        sweep = reach_speed(spline, t_left, t_right, reach) * (t_right - t_left)
        last = left * factor + 1  # no row between is wanted unless one could be closer:
        for k in range(obstacles_count):  # none is closer than the ends' mean less the sweep
            if 0.5 * (known[left, k] + known[right, k] - sweep) < min(out[k], below):
                last = right * factor
        for row in range(left * factor + 1, last):
            _position(spline, duration * row / (dense - 1), q, scratch)
            move_left, move_right = 0.0, 0.0
            for i in range(n):
                move_left += reach[i] * abs(q[i] - q_left[i])
                move_right += reach[i] * abs(q[i] - q_right[i])
            wanted = False
            for k in range(obstacles_count):
                if max(known[left, k] - move_left, known[right, k] - move_right) < min(out[k], below):
                    wanted = True
            if wanted:
                _distances_at(model, obstacles, poses, data, q, row_distances)
                for k in range(obstacles_count):
                    out[k] = min(out[k], row_distances[k])
        left = right
        for i in range(n):
            q_left[i] = q_right[i]


@njit(cache=True, nogil=True)
def refine_clearance(model, obstacles, poses, splines, refinement):
    """Exact minimum distance per obstacle over a grid ``refinement.factor`` times finer than a
    computed one.

    ``refinement.known`` (B, F, K) are the distances of a fine grid from
    ``evaluate_trajectories`` (rows not computed are ``inf``; every ``stride``-th
    is).  Each new row lies between two computed rows a and b; it is computed only
    if the reach bound ``max(d_a - move_a, d_b - move_b)`` (see
    ``evaluate_trajectories``) is below the smallest distance known so far, which
    starts at the known grid's minimum: so the result is the minimum over all
    (F - 1) * factor + 1 rows, at the cost of the few rows that could hold it.
    Only rows that could be closer than ``refinement.below`` are computed: a result
    under it is the exact minimum, one at or above it says only that the minimum is
    not under it (``inf``: always exact; 0: enough for a verdict).  A whole interval
    is passed over without sampling the spline when even its fastest point
    (``spline.reach_speed``) could not bring a row that close.

    Returns:
        (B, K) smallest distance per obstacle on the refined grid.
    """
    model, obstacles, splines = Model(*model), Obstacles(*obstacles), Splines(*splines)
    refinement = Refinement(*refinement)
    batch, _, obstacles_count = refinement.known.shape
    out = np.empty((batch, obstacles_count))
    data, joints = new_data(model, obstacles_count), np.empty((5, model.reach.shape[0]))
    row_distances = np.empty(obstacles_count)
    for b in range(batch):
        spline = Spline(splines.times[b], splines.positions[b], splines.coefficients[b])
        reset_guesses(data)
        _refine_candidate(model, obstacles, poses[b], spline, refinement, b, data, joints, row_distances, out[b])
    return out
