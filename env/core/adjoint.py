"""Reverse mode of one candidate's evaluation: from the cost's sensitivities to its samples
back to its knots.

``trajectory_vjp`` takes the adjoint of every quantity the cost reads from
``evaluate.evaluate_trajectories`` — the torques and velocities on the cost grid,
the distances at the few fine-grid rows where a refined minimum sits, and the
spline's coefficients directly (the limit extremes) — and adds what they imply
to the adjoints of the knot times and positions.  Each sample runs the forward
pass once (``frames``, ``rnea`` into ``Data``) and the reverse pass reads it:

* recursive Newton–Euler (``dynamics.rnea_vjp``) and forward kinematics
  (``kinematics.kinematics_vjp``);
* the capsule-to-obstacle distance at its closest pair (``distance.distance_vjp``);
* the sample's instant, T s / (N - 1) in a segment that starts at a knot time
  (``spline.sample_vjp``), then the clamped spline's solve (``spline.spline_vjp``).

Its cost is a few times one sample's primal work, whatever the number of design
variables.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from viapoint.env.core.distance import distance_vjp
from viapoint.env.core.dynamics import rnea, rnea_vjp
from viapoint.env.core.kinematics import frames, kinematics_vjp
from viapoint.env.core.spline import sample_vjp, segment_of, spline_state, spline_vjp
from viapoint.env.core.structures import LEAF, KnotAdjoint, Model, Obstacles, Seeds, Spline, new_adjoint, new_data

__all__ = ["trajectory_vjp"]


@njit(**LEAF)
def _forward(model, spline, t, data, q, qd, qdd):
    """The candidate's state at instant t, and its link frames into ``data``."""
    spline_state(spline, t, segment_of(spline.times, t, 0), q, qd, qdd)
    frames(model, data, q)


@njit(**LEAF)
def _samples_vjp(model, spline, seeds, knot, data, bar, state):
    """The cost grid's samples in reverse: torques and velocities onto the knots."""
    q, qd, qdd, tau = state[0], state[1], state[2], state[3]
    samples, velocity_seeds, torque_seeds = seeds.torque.shape[0], seeds.velocity, seeds.torque
    duration = spline.times[spline.coefficients.shape[0]]
    for sample in range(samples):
        fraction = sample / (samples - 1)
        t = duration * fraction
        _forward(model, spline, t, data, q, qd, qdd)
        rnea(model, data, qd, qdd, tau)
        bar.q[:], bar.qdd[:], bar.point[:], bar.rotation[:] = 0.0, 0.0, 0.0, 0.0
        for i in range(q.shape[0]):
            bar.qd[i] = velocity_seeds[sample, i]
        rnea_vjp(model, data, qd, qdd, torque_seeds[sample], bar)
        kinematics_vjp(model, data, bar)
        sample_vjp(spline, t, fraction, bar, knot)


@njit(**LEAF)
def _rows_vjp(model, obstacles, poses, spline, seeds, knot, data, bar, state):
    """The fine-grid rows the cost reads distances of, in reverse, onto the knots."""
    q, qd, qdd = state[0], state[1], state[2]
    duration = spline.times[spline.coefficients.shape[0]]
    bar.qdd[:], bar.qd[:] = 0.0, 0.0
    for r in range(seeds.row_fraction.shape[0]):
        fraction = seeds.row_fraction[r]
        t = duration * fraction
        _forward(model, spline, t, data, q, qd, qdd)
        bar.q[:], bar.point[:], bar.rotation[:] = 0.0, 0.0, 0.0
        distance_vjp(model, obstacles, poses, data, seeds.row_obstacle[r], seeds.row_weight[r], bar)
        kinematics_vjp(model, data, bar)
        sample_vjp(spline, t, fraction, bar, knot)


@njit(cache=True, nogil=True)
def trajectory_vjp(model, obstacles, poses, spline, seeds, knot):
    """Add to ``knot`` (a ``KnotAdjoint``: its coefficients' adjoints are read, then overwritten)
    what the seeds on one candidate's samples imply for its knot times and positions.

    Args:
        model, obstacles: The robot and the obstacles' shapes.
        poses: (K, 4, 3) this candidate's obstacle poses (``structures.Obstacles``).
        spline: The candidate's knots and coefficients, as evaluated.
        seeds: Adjoints of its cost-grid torques and velocities (N samples, both ends) and
            of its distances at fine-grid rows, placed at fractions of T.
        knot: Where the knot adjoints accumulate.
    """
    model, obstacles, spline = Model(*model), Obstacles(*obstacles), Spline(*spline)
    seeds, knot = Seeds(*seeds), KnotAdjoint(*knot)
    data, bar, state = new_data(model), new_adjoint(model), np.empty((4, model.rotor.shape[0]))
    _samples_vjp(model, spline, seeds, knot, data, bar, state)
    _rows_vjp(model, obstacles, poses, spline, seeds, knot, data, bar, state)
    spline_vjp(spline, knot)
