"""A plan sampled at a controller's rate: t, q, q̇, q̈ and τ per joint, as CSV or as a ROS
``trajectory_msgs/JointTrajectory``.

The timing is the plan's own (its clamped cubic spline) or the retimed one of its path
(``retime.executable``: toppra's time-optimal timing, or, where the problem limits the jerk or
the torque rate, its jerk-bounded average, which a controller with those limits can follow).
Torques are PyBullet's inverse dynamics of the robot as the problem loads it (actuator inertia
and joint friction included), the physics the plan was costed with.
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from viapoint.env.motion.retime import Retiming, executable, retime_plan
from viapoint.env.problem import Problem
from viapoint.env.problem.limits import ActuatorLimits

__all__ = ["MAX_POINTS", "ExportedTrajectory", "export_trajectory", "instants"]

#: The most instants one export holds (a 100 s motion at 10 kHz).
MAX_POINTS = 1_000_000
Timing = Literal["planned", "retimed"]


@dataclass(frozen=True)
class ExportedTrajectory:
    """A trajectory on a uniform grid of instants, the last one the motion's end.

    Attributes:
        joint_names: The planned joints, in the order of every row.
        t: (S,) seconds from the start.
        q, qd, qdd, torque: (S, n) rad, rad/s, rad/s², N m.
        rate_hz: The grid's rate.
        timing: ``"planned"`` (the spline's) or ``"retimed"`` (``retime.executable``).
    """

    joint_names: tuple[str, ...]
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    torque: np.ndarray
    rate_hz: float
    timing: Timing

    def csv(self) -> str:
        """One row per instant: t, then q, qd, qdd and tau of each joint."""
        header = ["t"] + [f"{quantity}_{name}" for quantity in ("q", "qd", "qdd", "tau") for name in self.joint_names]
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(header)
        table = np.column_stack([self.t, self.q, self.qd, self.qdd, self.torque])
        writer.writerows([repr(float(v)) for v in row] for row in table)
        return buffer.getvalue()

    def joint_trajectory(self) -> dict:
        """The fields of a ROS 2 ``trajectory_msgs/msg/JointTrajectory`` (``time_from_start`` a
        ``builtin_interfaces/Duration``: whole seconds and nanoseconds)."""
        points = []
        for row, t in enumerate(self.t.tolist()):
            seconds = math.floor(t)
            nanoseconds = min(round((t - seconds) * 1e9), 999_999_999)
            points.append({"positions": self.q[row].tolist(), "velocities": self.qd[row].tolist(),
                           "accelerations": self.qdd[row].tolist(), "effort": self.torque[row].tolist(),
                           "time_from_start": {"sec": int(seconds), "nanosec": int(nanoseconds)}})
        return {"header": {"frame_id": ""}, "joint_names": list(self.joint_names), "points": points}

    def json(self) -> str:
        return json.dumps(self.joint_trajectory())


def instants(duration: float, rate_hz: float) -> np.ndarray:
    """0, 1/rate, 2/rate, … up to the duration, and the duration itself last."""
    steps = math.floor(duration * rate_hz + 1e-9)
    t = np.arange(steps + 1) / rate_hz
    return t if abs(t[-1] - duration) <= 1e-12 else np.append(t, duration)


def export_trajectory(problem: Problem, x: np.ndarray, rate_hz: float, timing: Timing = "planned",
                      limits: ActuatorLimits | None = None, retiming: Retiming | None = None,
                      max_points: int = MAX_POINTS) -> ExportedTrajectory:
    """Design ``x`` of ``problem`` sampled at ``rate_hz`` with the planned or the retimed timing
    (``limits``: the retiming's, default the problem's; ``retiming``: the timing to export,
    already computed for them, ``retime.executable``'s; ``max_points``: the most instants).

    Raises:
        ValueError: A rate that is not positive and finite, too many instants, or a retiming
            the problem's limits leave undefined (none at all).
    """
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate_hz: must be positive and finite, got {rate_hz!r}")
    x = np.asarray(x, dtype=float)
    if timing == "planned":
        spline = problem.spline(x)
        duration = spline.duration
    elif timing == "retimed":
        retiming = retiming or retime_plan(problem, x, limits)
        if retiming is None:
            raise ValueError("timing: the problem has no velocity, acceleration or torque limits to retime under")
        retiming = executable(problem, retiming, limits)
        duration = retiming.duration_s
    else:
        raise ValueError(f"timing: must be 'planned' or 'retimed', got {timing!r}")
    if duration * rate_hz + 1 > max_points:
        raise ValueError(f"rate_hz: {duration:.3g} s at {rate_hz:g} Hz is more than {max_points:,} instants")
    t = instants(duration, rate_hz)
    if timing == "planned":
        motion = spline.sample(t)
        q, qd, qdd = motion.q, motion.qd, motion.qdd
    else:
        q, qd, qdd = retiming.state(t)
    torque = problem.scene.inverse_dynamics(q, qd, qdd)
    return ExportedTrajectory(tuple(problem.scene.joint_names), t, q, qd, qdd, torque, float(rate_hz), timing)
