"""Replay a plan in PyBullet's forward dynamics: does the robot follow it?

The planned spline is sampled at the simulation rate; PyBullet's inverse dynamics of
those samples is the feed-forward torque.  Each step reads the joint state, commands
``TORQUE_CONTROL`` (the default velocity motors switched off) and steps the world
(semi-implicit Euler).  With feedback a PD term closes the loop; without it the run
shows how far the plan's torques alone carry the robot, a physics consistency check
of the inverse dynamics the plan was costed with.  The joints keep the URDF's damping, as
loaded (PyBullet applies it), and where the robot's data has smoothed Coulomb friction each
step resists the joints with it at their measured rates: the simulated arm has the
friction the plan was costed with (``robot.friction``).  PyBullet's default link velocity
damping, which no model has, is set to zero; a rotor's inertia (``actuator_inertia``) is
the motor's to accelerate, so the links receive the torque without it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from viapoint.env.robot.quiet import quiet_native_output

with quiet_native_output():
    import pybullet

from viapoint.env.problem.problem import Problem
from viapoint.env.robot.scene import Scene

__all__ = ["Replay", "Simulation", "replay", "simulate"]

#: The PD loop's natural frequency (rad/s): gains Kp = M w^2, Kd = 2 M w with M the mass matrix
#: (actuator inertia included) at the planned configuration, so that with an exact model every
#: joint's error is a critically damped oscillator of this frequency.  Gains from M's diagonal
#: alone leave M^-1 diag(M) in the loop, whose largest eigenvalue (near 500 for the Panda's
#: identified inertias) puts a mode past what a 1 kHz step integrates stably.
PD_FREQUENCY = 2 * np.pi * 5.0


@dataclass(frozen=True)
class Replay:
    """One simulated run against the plan, sampled at every step.

    Attributes:
        t: (K,) times (s).
        planned, measured: (K, n) joint positions (rad).
        commanded: (K, n) motor torques (N m), after any saturation.
        saturated: (K, n) whether the limit clipped the command.
        ee_error_m: Distance of the end effector at the end from the planned one.
        first_contact_s: When the robot first touched an obstacle (None: never).
    """

    t: np.ndarray
    planned: np.ndarray
    measured: np.ndarray
    commanded: np.ndarray
    saturated: np.ndarray
    ee_error_m: float
    first_contact_s: float | None

    def trajectory(self) -> dict:
        """The replay itself, one row per step: the plan, the measured joints, the commands."""
        return {"t": self.t.tolist(), "planned_q": self.planned.tolist(), "measured_q": self.measured.tolist(),
                "commanded_torque": self.commanded.tolist(), "saturated": self.saturated.tolist()}

    def summary(self, limits: np.ndarray | None, first_s: float = 1.0) -> dict:
        error = np.abs(self.measured - self.planned)
        early = self.t <= first_s
        peak = np.max(np.abs(self.commanded), axis=0)
        return {
            "rms_error_rad": np.sqrt(np.mean(error**2, axis=0)).tolist(),
            "max_error_rad": error.max(axis=0).tolist(),
            f"max_error_first_{first_s:g}_s_rad": error[early].max(axis=0).tolist(),
            "final_error_rad": error[-1].tolist(),
            "ee_error_m": self.ee_error_m,
            "peak_torque_Nm": peak.tolist(),
            "torque_over_limit": None if limits is None else (peak / limits).tolist(),
            "saturated": bool(self.saturated.any()),
            "saturated_share": float(self.saturated.any(axis=1).mean()),
            "first_contact_s": self.first_contact_s,
        }


def _prepare(scene: Scene, rate_hz: float) -> None:
    client, body = scene.client, scene.body
    client.setTimeStep(1.0 / rate_hz)
    for link in range(-1, client.getNumJoints(body)):
        client.changeDynamics(body, link, linearDamping=0.0, angularDamping=0.0)
    joints = list(range(client.getNumJoints(body)))
    movable = [j for j in joints if client.getJointInfo(body, j)[2] != pybullet.JOINT_FIXED]
    client.setJointMotorControlArray(body, movable, pybullet.VELOCITY_CONTROL, forces=[0.0] * len(movable))
    # joints the plan does not move (a gripper's fingers) are held where they are
    others = [j for j in movable if j not in scene.joint_indices]
    if others:
        client.setJointMotorControlArray(body, others, pybullet.POSITION_CONTROL,
                                         targetPositions=[0.0] * len(others), forces=[1e3] * len(others))


def replay(problem: Problem, x: np.ndarray, *, feedback: bool = True, rate_hz: float = 1000.0,
           limits: np.ndarray | None = None) -> Replay:
    """Simulate design ``x`` of ``problem`` in a world of its own (the problem's scene is left alone).

    Args:
        problem: The problem the plan was made for.
        x: The plan's design vector (physical units).
        feedback: Feed-forward plus PD (True) or feed-forward only.
        rate_hz: Simulation rate (fixed step).
        limits: Torque limits per joint (N m); commands beyond them are clipped.
    """
    spline = problem.spline(np.asarray(x, dtype=float))
    duration = float(spline.knot_times[-1])
    steps = round(duration * rate_hz)
    t = np.minimum(np.arange(steps + 1) / rate_hz, duration)
    desired = spline.sample(t)
    scene = Scene(problem.robot, problem.scenario.obstacle_list(), problem.scenario.gravity)
    try:
        _prepare(scene, rate_hz)
        rotor = scene.actuator_inertia
        link_torque = scene.inverse_dynamics(desired.q, desired.qd, desired.qdd) - rotor * desired.qdd
        client, body, joints = scene.client, scene.body, scene.joint_indices
        scene.set_configuration(desired.q[0])
        measured, commanded = np.empty_like(desired.q), np.empty_like(desired.q)
        saturated = np.zeros(desired.q.shape, dtype=bool)
        contact = None
        for k in range(steps + 1):
            states = client.getJointStates(body, joints)
            q = np.array([s[0] for s in states])
            qd = np.array([s[1] for s in states])
            measured[k] = q
            motor = link_torque[k] + rotor * desired.qdd[k]
            if feedback:
                inertia = scene.mass_matrix(desired.q[k]) + np.diag(rotor)
                motor = motor + inertia @ (PD_FREQUENCY**2 * (desired.q[k] - q)
                                           + 2.0 * PD_FREQUENCY * (desired.qd[k] - qd))
            if limits is not None:
                saturated[k] = np.abs(motor) > limits
                motor = np.clip(motor, -limits, limits)
            commanded[k] = motor
            if k < steps:
                coulomb = scene.friction.torque(qd) - scene.friction.viscous * qd  # the damping is PyBullet's
                client.setJointMotorControlArray(body, joints, pybullet.TORQUE_CONTROL,
                                                 forces=(motor - rotor * desired.qdd[k] - coulomb).tolist())
                client.stepSimulation()
                if contact is None and client.getContactPoints(bodyA=body):
                    contact = float(t[k + 1])
        ee_error = float(np.linalg.norm(scene.end_effector(measured[-1]) - scene.end_effector(desired.q[-1])))
    finally:
        scene.close()
    return Replay(t, desired.q, measured, commanded, saturated, ee_error, contact)


@dataclass(frozen=True)
class Simulation:
    """The closed-loop and the open-loop replay of one plan (``viapoint simulate``)."""

    rate_hz: float
    limits: np.ndarray | None
    closed_loop: Replay
    open_loop: Replay

    def summary(self) -> dict:
        return {
            "rate_hz": self.rate_hz,
            "pd_frequency_hz": PD_FREQUENCY / (2 * np.pi),
            "torque_limits_Nm": None if self.limits is None else self.limits.tolist(),
            "feed_forward_and_pd": self.closed_loop.summary(self.limits),
            "open_loop": self.open_loop.summary(self.limits),
        }

    def figure(self, title: str = ""):
        """Tracking error of both runs (log scale) and the commanded torques against the limits."""
        from matplotlib.figure import Figure

        figure = Figure(figsize=(10, 4))
        error_axes, torque_axes = figure.add_subplot(1, 2, 1), figure.add_subplot(1, 2, 2)
        for run, label in ((self.closed_loop, "feed-forward + PD"), (self.open_loop, "feed-forward only")):
            error = np.abs(run.measured - run.planned).max(axis=1)
            error_axes.semilogy(run.t, np.maximum(error, 1e-12), label=label)
        error_axes.set(xlabel="t (s)", ylabel="largest joint error (rad)", title="tracking the plan")
        error_axes.grid(True, which="both", alpha=0.3)
        error_axes.legend(fontsize=8)
        run = self.closed_loop
        for j in range(run.commanded.shape[1]):
            line, = torque_axes.plot(run.t, run.commanded[:, j], label=f"joint {j + 1}")
            if self.limits is not None:
                for sign in (-1, 1):
                    torque_axes.axhline(sign * self.limits[j], color=line.get_color(), linestyle=":", linewidth=0.8)
        torque_axes.set(xlabel="t (s)", ylabel="commanded torque (N m)", title="torques (dotted: limits)")
        torque_axes.grid(True, alpha=0.3)
        torque_axes.legend(fontsize=7)
        if title:
            figure.suptitle(title, parse_math=False)  # a user's text, never mathtext
        figure.tight_layout()
        return figure


def simulate(problem: Problem, x: np.ndarray, rate_hz: float = 1000.0) -> Simulation:
    """Replay ``x`` with feed-forward plus PD and with feed-forward only, against the problem's
    torque limits."""
    limits = problem.actuator_limits["torque"]
    return Simulation(rate_hz, limits, replay(problem, x, feedback=True, rate_hz=rate_hz, limits=limits),
                      replay(problem, x, feedback=False, rate_hz=rate_hz, limits=limits))
