"""One compiled call evaluates a whole batch of trajectories.

For each candidate it walks the fine sample grid of its clamped spline once and,
at every cost-grid sample, computes the link frames, lower bounds of the distances
to the obstacles (from the enclosing capsules) and the recursive Newton–Euler
torques; exact distances (the fitted hulls) are computed only where they can
matter: where a bound is below the closest distance found so far, and between
cost samples only where the robot could come closer.  The same physics in numpy
(``robot.model``) and PyBullet itself are what the tests hold it against.

The kernels release the GIL (``nogil``): a job's progress reporter and its
time-limit watchdog keep running while a long batch is evaluated.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from viapoint.env.core.distance import capsule_ends, distance_to, distances, lower_bounds, tight_bound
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

__all__ = ["Samples", "configuration_distances", "configurations_clear", "evaluate_trajectories", "first_collision",
           "refine_clearance", "state_torques"]


class Samples(NamedTuple):
    """What ``evaluate_trajectories`` returns for B candidates."""

    q: np.ndarray  # (B, N, n) on the cost grid
    qd: np.ndarray
    qdd: np.ndarray
    torque: np.ndarray
    distances: np.ndarray  # (B, F, K) on the fine grid: see ``evaluate_trajectories``
    end_effector: np.ndarray  # (B, 3) at t = T


class Column(NamedTuple):
    """One candidate's fine grid of distances as it is being computed."""

    values: np.ndarray  # (F, K) lower bounds, exact where ``exact``; inf where not computed
    exact: np.ndarray  # (F, K) bool
    best: np.ndarray  # (K,) the smallest exact value so far
    tight: np.ndarray  # (F, K) bool: the bound is raised by the hulls' (``distance.tight_bound``)


@njit(**LEAF)
def _distances_at(model, obstacles, poses, data, q, out):
    frames(model, data, q)
    distances(model, obstacles, poses, data, out)


@njit(**LEAF)
def _walk(model, obstacles, poses, spline, grid, data, q_fine, rates, out, b, column):
    """Candidate b's fine grid of positions into q_fine, and on its cost grid the motion and the
    torques into ``out`` (a ``Samples``) and the distances' lower bounds into ``column``; rates
    (2, n) is scratch."""
    times, segments = spline.times, spline.coefficients.shape[0]
    samples, stride = grid.samples, grid.stride
    q_out, qd_out, qdd_out, torque = out.q[b], out.qd[b], out.qdd[b], out.torque[b]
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
            lower_bounds(model, obstacles, poses, data, column.values[row], column.exact[row])
        rnea(model, data, qd, qdd, torque[k])
        for i in range(n):
            q_out[k, i] = q_fine[row, i]
            qd_out[k, i] = qd[i]
            qdd_out[k, i] = qdd[i]
        if row == fine - 1:
            link_point(data, model.ee_link, model.ee_offset, out.end_effector[b])


@njit(**LEAF)
def _make_exact(model, obstacles, poses, data, q, column, row, k):
    """Row ``row``'s distance to obstacle k exact, at configuration q (frames are computed anew)."""
    frames(model, data, q)
    capsule_ends(model, data)
    column.values[row, k] = distance_to(model, obstacles, poses, data, k)
    column.exact[row, k] = True


@njit(**LEAF)
def _tighten(model, obstacles, poses, data, q, column, row, k, ceiling):
    """Row ``row``'s bound for obstacle k raised by the hulls' (``distance.tight_bound``), at q."""
    frames(model, data, q)
    capsule_ends(model, data)
    column.values[row, k], column.exact[row, k] = tight_bound(model, obstacles, poses, data, k, ceiling)
    column.tight[row, k] = True


@njit(**LEAF)
def _settle(model, obstacles, poses, data, q_fine, column):
    """Make each obstacle's smallest computed value exact, again until the smallest one is:
    then no other row (a lower bound at least as large) can be closer; it is ``column.best``.
    A row's bound is tightened before its exact distance is computed: often it then rises
    above the next one, which is visited instead."""
    values, exact = column.values, column.exact
    fine, obstacles_count = values.shape
    for k in range(obstacles_count):
        while True:
            lowest, second = 0, np.inf
            for row in range(1, fine):
                if values[row, k] < values[lowest, k]:
                    lowest, second = row, values[lowest, k]
                elif values[row, k] < second:
                    second = values[row, k]
            if exact[lowest, k] or not math.isfinite(values[lowest, k]):
                column.best[k] = values[lowest, k]
                break
            if column.tight[lowest, k]:
                _make_exact(model, obstacles, poses, data, q_fine[lowest], column, lowest, k)
            else:
                _tighten(model, obstacles, poses, data, q_fine[lowest], column, lowest, k, second)


@njit(**LEAF)
def _fill_between(model, obstacles, poses, data, q_fine, stride, column, done):
    """Fill the fine rows between cost samples where the robot could be closer to some obstacle
    than the closest found so far (their bounds, and the exact distance where a bound is under
    it); ``done`` (F,) says which rows are computed."""
    values, best = column.values, column.best
    fine, obstacles_count = values.shape
    reach = model.reach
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
            if max(values[left, k] - move_left, values[right, k] - move_right) < best[k]:
                wanted = True
        if not wanted:
            continue
        frames(model, data, q_fine[row])
        lower_bounds(model, obstacles, poses, data, values[row], column.exact[row])
        done[row] = True
        for k in range(obstacles_count):  # the capsules' ends are this row's
            if values[row, k] < best[k] and not column.exact[row, k]:
                values[row, k], column.exact[row, k] = tight_bound(model, obstacles, poses, data, k, best[k])
            if values[row, k] < best[k] and not column.exact[row, k]:
                values[row, k] = distance_to(model, obstacles, poses, data, k)
                column.exact[row, k] = True
            best[k] = min(best[k], values[row, k])


@njit(**LEAF)
def _neighbours(model, obstacles, poses, data, q_fine, column, done):
    """The rows beside each obstacle's minimum computed exactly too, so that its refinement is exact."""
    values, exact = column.values, column.exact
    fine, obstacles_count = values.shape
    for k in range(obstacles_count):
        lowest = 0
        for row in range(fine):
            if values[row, k] < values[lowest, k]:
                lowest = row
        for row in (lowest - 1, lowest + 1):
            if not 0 <= row < fine or exact[row, k]:
                continue
            if not done[row]:  # a row the reach bound passed over: the other obstacles' bounds too
                frames(model, data, q_fine[row])
                lower_bounds(model, obstacles, poses, data, values[row], exact[row])
                done[row] = True
            if not exact[row, k]:
                _make_exact(model, obstacles, poses, data, q_fine[row], column, row, k)


@njit(cache=True, nogil=True)
def evaluate_trajectories(model, obstacles, poses, splines, grid):
    """Sample, kinematics, distances and dynamics of a batch of splines.

    Distances are wanted on a grid ``grid.stride`` times finer than the cost grid,
    but only where they can matter.  Every cost sample gets a lower bound per obstacle
    from the enclosing capsules (exact for links without a fitted hull); the smallest
    is made exact, again until the smallest is (``_settle``).  A fine sample between
    cost samples i and i + 1 is computed only if the robot could be closer to some
    obstacle there than the closest distance found so far: no point of the robot moves
    more than ``sum_j reach_j |q_j(f) - q_j(i)|`` from its place at sample i, so the
    distance at f is at least ``d_i`` minus that (and likewise from i + 1).  So each
    column holds lower bounds, ``inf`` at rows skipped, and exact values wherever a
    bound was under the closest distance: its minimum and the minimum's two neighbours
    are exact and equal those of the full fine grid.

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
    exact, best = np.zeros((fine, obstacles_count), dtype=np.bool_), np.empty(obstacles_count)
    tight = np.zeros((fine, obstacles_count), dtype=np.bool_)
    done = np.zeros(fine, dtype=np.bool_)
    for b in range(batch):
        spline = Spline(splines.times[b], splines.positions[b], splines.coefficients[b])
        column = Column(out.distances[b], exact, best, tight)
        exact[:] = False
        tight[:] = False
        reset_guesses(data)
        _walk(model, obstacles, poses[b], spline, grid, data, q_fine, rates, out, b, column)
        if obstacles_count == 0:
            continue
        _settle(model, obstacles, poses[b], data, q_fine, column)
        if stride > 1:
            _fill_between(model, obstacles, poses[b], data, q_fine, stride, column, done)
        else:
            done[:] = True
        _neighbours(model, obstacles, poses[b], data, q_fine, column, done)
    return out


@njit(cache=True, nogil=True)
def configuration_distances(model, obstacles, poses, configurations):
    """The exact smallest signed distance to each obstacle at each configuration (S, n), the
    obstacles at ``poses`` (S, K, 4, 3): (S, K)."""
    model, obstacles = Model(*model), Obstacles(*obstacles)
    count = obstacles.kind.shape[0]
    out = np.empty((configurations.shape[0], count))
    data = new_data(model, count)
    for row in range(configurations.shape[0]):
        reset_guesses(data)  # each configuration's value its own, whatever comes before it
        _distances_at(model, obstacles, poses[row], data, configurations[row], out[row])
    return out


@njit(**LEAF)
def _clear_at(model, obstacles, poses, data, q, bounds, exact):
    """Whether configuration q keeps off every obstacle: the capsules' lower bounds decide where
    they are positive, and only obstacles they cannot clear get the exact distance."""
    reset_guesses(data)
    frames(model, data, q)
    lower_bounds(model, obstacles, poses, data, bounds, exact)
    for k in range(obstacles.kind.shape[0]):
        if bounds[k] <= 0.0 and (exact[k] or distance_to(model, obstacles, poses, data, k) <= 0.0):
            return False
    return True


@njit(cache=True, nogil=True)
def configurations_clear(model, obstacles, poses, configurations):
    """Whether each configuration (S, n) keeps off every obstacle, the obstacles at ``poses``
    (K, 4, 3): (S,) bool, ``configuration_distances``' minimum > 0 at a broad phase's cost
    where the capsules clear it."""
    model, obstacles = Model(*model), Obstacles(*obstacles)
    count = obstacles.kind.shape[0]
    out = np.empty(configurations.shape[0], dtype=np.bool_)
    bounds, exact, data = np.empty(count), np.zeros(count, dtype=np.bool_), new_data(model, count)
    for row in range(configurations.shape[0]):
        out[row] = _clear_at(model, obstacles, poses, data, configurations[row], bounds, exact)
    return out


@njit(cache=True, nogil=True)
def first_collision(model, obstacles, poses, configurations):
    """The first row of ``configurations`` (S, n) that touches an obstacle, or -1 (a motion check
    needs no more than that)."""
    model, obstacles = Model(*model), Obstacles(*obstacles)
    count = obstacles.kind.shape[0]
    bounds, exact, data = np.empty(count), np.zeros(count, dtype=np.bool_), new_data(model, count)
    for row in range(configurations.shape[0]):
        if not _clear_at(model, obstacles, poses, data, configurations[row], bounds, exact):
            return row
    return -1


@njit(cache=True, nogil=True)
def state_torques(model, q, qd, qdd):
    """The joint torques (S, n) of the states q, qd, qdd (S, n) each, rotor inertia included."""
    model = Model(*model)
    out = np.empty_like(q)
    data = new_data(model, 0)
    for row in range(q.shape[0]):
        frames(model, data, q[row])
        rnea(model, data, qd[row], qdd[row], out[row])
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
