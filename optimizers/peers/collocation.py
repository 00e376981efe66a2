"""The optimal-control bound of the power criterion: the least f3 any smooth motion reaches.

At a fixed duration T, from the problem's start at rest to rest on its goal, clear of its
obstacles and inside its joint limits, the least ``f3 = ∫ Σ (τ_i q̇_i)² dt`` over all
twice-differentiable motions, by direct collocation with CasADi and IPOPT.  The motion is a
C² piecewise cubic over N equal intervals (node positions, rates and accelerations, the
acceleration linear on each interval: the Hermite conditions below are exact for it); f3 is
Simpson's rule on each interval, at the nodes and the exact midpoint states; the torques are
the robot's recursive Newton–Euler inverse dynamics written for CasADi from the URDF model the
hot path reads (``inverse_dynamics_function``; the tests hold it against PyBullet's).  The
clearance is kept at every node and midpoint for capsule links against point and sphere
obstacles (the study arms').  Several starts (the clamped cubic to each inverse-kinematics
solution of the goal, and perturbations of it) are solved on N/2 intervals; the best is
refined on N, and the change between the two estimates the discretisation error.

The optimum spends large torques where q̇ = 0 (they cost nothing in f3): it bounds what a
trajectory family can reach, it is not a motion to run.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from viapoint.env.problem.problem import Problem
from viapoint.env.problem.spline import JointSpline
from viapoint.env.robot.model import RigidBodyModel

__all__ = ["CollocationOptions", "PowerBound", "PowerBoundSolver", "inverse_dynamics_function"]


@dataclass(frozen=True)
class CollocationOptions:
    """How the bound is computed.

    Attributes:
        intervals: N, the finest grid's intervals (the starts are solved on N / 2).
        starts: Starting motions tried on the coarse grid.
        seed: Draws the perturbed starts.
        tolerance: IPOPT's convergence tolerance.
        max_iterations: IPOPT's iteration limit per solve.
    """

    intervals: int = 400
    starts: int = 4
    seed: int = 0
    tolerance: float = 1e-10
    max_iterations: int = 3000

    def __post_init__(self) -> None:
        if not (isinstance(self.intervals, int) and 8 <= self.intervals <= 4000 and self.intervals % 2 == 0):
            raise ValueError(f"intervals: an even number from 8 to 4000, got {self.intervals!r}")
        if not (isinstance(self.starts, int) and 1 <= self.starts <= 64):
            raise ValueError(f"starts: from 1 to 64, got {self.starts!r}")
        if not (np.isfinite(self.tolerance) and 0 < self.tolerance < 1):
            raise ValueError(f"tolerance: a number in (0, 1), got {self.tolerance!r}")


@dataclass
class PowerBound:
    """The optimum found and how it was found.

    Attributes:
        duration_s: T.
        f3: The least f3 (W² s): ``2 f3_fine - f3_coarse``, the grids' optima extrapolated to a
            vanishing step (they converge as 1/N).
        f3_fine: The optimum on N intervals (a motion's f3: above the least).
        f3_coarse: The same on N / 2.
        discretisation_error: |f3_fine - f3_coarse| / f3, the extrapolation's size.
        intervals: N of the fine grid.
        starts_converged: How many coarse starts IPOPT solved.
        t, q, qd, qdd, torque: The optimal motion on the fine grid's nodes.
        solve_s: Wall time of every solve.
    """

    duration_s: float
    f3: float
    f3_fine: float
    f3_coarse: float
    discretisation_error: float
    intervals: int
    starts_converged: int
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    torque: np.ndarray
    solve_s: float
    coarse_values: list[float] = field(default_factory=list)

    @property
    def peak_torque(self) -> np.ndarray:
        """Each joint's largest |torque| on the fine grid (N m)."""
        return np.max(np.abs(self.torque), axis=0)

    def as_dict(self) -> dict:
        return {"duration_s": self.duration_s, "f3_optimal_control": self.f3, "f3_fine": self.f3_fine,
                "f3_coarse": self.f3_coarse,
                "discretisation_error": self.discretisation_error, "intervals": self.intervals,
                "starts_converged": self.starts_converged, "coarse_values": self.coarse_values,
                "peak_torque_Nm": self.peak_torque.tolist(), "solve_s": self.solve_s}


def _casadi():
    try:
        import casadi
    except ImportError as error:  # the bound is optional: say what to install
        raise RuntimeError("the optimal-control bound needs CasADi: pip install 'viapoint[bound]'") from error
    return casadi


def _rodrigues(ca, axis: np.ndarray, angle):
    """Rot(axis, angle) = I + sin K + (1 - cos) K², as a CasADi 3 × 3."""
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return ca.DM(np.eye(3)) + ca.sin(angle) * ca.DM(K) + (1.0 - ca.cos(angle)) * ca.DM(K @ K)


def _forward(ca, model: RigidBodyModel, q) -> tuple[list, list]:
    """World rotations and origins of every link at the symbolic configuration q."""
    rotations, origins = [], []
    for link in model.links:
        joint = ca.DM(link.rotation)
        if link.slot >= 0:
            joint = joint @ _rodrigues(ca, link.axis, q[link.slot])
        if link.parent < 0:
            rotations.append(joint)
            origins.append(ca.DM(link.translation))
        else:
            R = rotations[link.parent]
            rotations.append(R @ joint)
            origins.append(origins[link.parent] + R @ ca.DM(link.translation))
    return rotations, origins


def inverse_dynamics_function(model: RigidBodyModel, gravity: np.ndarray):
    """``tau = f(q, qd, qdd)`` (each n × 1) as a CasADi Function: recursive Newton–Euler in world
    coordinates, the base accelerated by -gravity, plus the rotor inertia and the friction."""
    ca = _casadi()
    n = model.dof
    q, qd, qdd = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("qdd", n)
    rotations, origins = _forward(ca, model, q)
    count = len(model.links)
    omega, alpha, accel, axes = [None] * count, [None] * count, [None] * count, [None] * count
    force, moment = [ca.SX.zeros(3)] * count, [ca.SX.zeros(3)] * count
    for k, link in enumerate(model.links):
        R, origin = rotations[k], origins[k]
        if link.parent < 0:
            w, dw, a = ca.SX.zeros(3), ca.SX.zeros(3), ca.DM(-np.asarray(gravity, dtype=float))
        else:
            j = link.parent
            w, dw, lever = omega[j], alpha[j], origin - origins[j]
            a = accel[j] + ca.cross(dw, lever) + ca.cross(w, ca.cross(w, lever))
        if link.slot >= 0:
            z = R @ ca.DM(link.axis)
            spin = z * qd[link.slot]
            dw = dw + z * qdd[link.slot] + ca.cross(w, spin)
            w = w + spin
            axes[k] = z
        omega[k], alpha[k], accel[k] = w, dw, a
        arm = R @ ca.DM(link.com)
        com_accel = a + ca.cross(dw, arm) + ca.cross(w, ca.cross(w, arm))
        inertia = R @ ca.DM(link.inertia) @ R.T
        force[k] = link.mass * com_accel
        moment[k] = inertia @ dw + ca.cross(w, inertia @ w) + ca.cross(arm, force[k])
    torque = [None] * n
    for k in range(count - 1, -1, -1):
        link = model.links[k]
        if link.slot >= 0:
            torque[link.slot] = ca.dot(axes[k], moment[k])
        if link.parent >= 0:
            j = link.parent
            lever = origins[k] - origins[j]
            force[j] = force[j] + force[k]
            moment[j] = moment[j] + moment[k] + ca.cross(lever, force[k])
    friction = model.friction
    sigmoid = lambda x: 1.0 / (1.0 + ca.exp(-x))  # noqa: E731
    tau = ca.vertcat(*torque) + ca.DM(model.actuator_inertia) * qdd + ca.DM(friction.viscous) * qd
    if np.any(friction.amplitude):
        slope, offset = ca.DM(friction.slope), ca.DM(friction.offset)
        tau = tau + ca.DM(friction.amplitude) * (sigmoid(slope * (qd + offset)) - sigmoid(slope * offset))
    return ca.Function("inverse_dynamics", [q, qd, qdd], [tau])


def _tool_function(problem: Problem):
    """``p = f(q)``: the tool point, as the hot path places it."""
    ca = _casadi()
    model, kernel = problem.evaluator.model, problem.evaluator.kernel_model
    q = ca.SX.sym("q", model.dof)
    rotations, origins = _forward(ca, model, q)
    link = int(kernel.ee_link)
    return ca.Function("tool", [q], [origins[link] + rotations[link] @ ca.DM(np.asarray(kernel.ee_offset))])


def _clearance_function(problem: Problem):
    """``c = f(q)``: per (capsule, obstacle) pair, squared distance from the obstacle's centre to
    the capsule's axis less the squared sum of their radii (>= 0: clear)."""
    ca = _casadi()
    evaluator, model = problem.evaluator, problem.evaluator.model
    kinds = {o.kind for o in problem.scene.obstacles}
    if not kinds <= {"point", "sphere"} or not evaluator.exact:
        raise ValueError("bound: obstacles must be points or spheres and the links capsules (the study arms'), "
                         f"got {sorted(kinds)} obstacles")
    q = ca.SX.sym("q", model.dof)
    rotations, origins = _forward(ca, model, q)
    rows = []
    for capsule, shape in zip(evaluator.capsules, evaluator.shapes, strict=True):
        k = model.index[capsule.link]
        a = origins[k] + rotations[k] @ ca.DM(capsule.a)
        b = origins[k] + rotations[k] @ ca.DM(capsule.b)
        for obstacle, centre in zip(problem.scene.obstacles, problem.obstacle_centres(), strict=True):
            radius = shape.radius + (obstacle.radius if obstacle.kind == "sphere" else 0.0)
            axis, offset = b - a, ca.DM(centre) - a
            s = ca.fmin(ca.fmax(ca.dot(offset, axis) / ca.dot(axis, axis), 0.0), 1.0)
            gap = offset - s * axis
            rows.append(ca.dot(gap, gap) - radius**2)
    return ca.Function("clearance", [q], [ca.vertcat(*rows) if rows else ca.SX.zeros(0)])


def _program(problem: Problem, intervals: int, options: CollocationOptions, functions):
    """The collocation NLP on ``intervals`` intervals, the duration its parameter: (solver, bounds,
    unpack)."""
    ca = _casadi()
    dynamics, tool, clearance = functions
    duration = ca.MX.sym("T")
    n, N, h = problem.dof, intervals, duration / intervals
    Q, V, A = ca.MX.sym("Q", n, N + 1), ca.MX.sym("V", n, N + 1), ca.MX.sym("A", n, N + 1)
    q0, q1, v0, v1, a0, a1 = Q[:, :-1], Q[:, 1:], V[:, :-1], V[:, 1:], A[:, :-1], A[:, 1:]
    # a C² cubic on each interval: the Hermite conditions with a linear acceleration
    position = q1 - q0 - h / 2 * (v0 + v1) - h**2 / 12 * (a0 - a1)
    rate = v1 - v0 - h / 2 * (a0 + a1)
    qm = (q0 + q1) / 2 + h / 8 * (v0 - v1)
    vm = 3 / (2 * h) * (q1 - q0) - (v0 + v1) / 4
    am = (a0 + a1) / 2
    nodes = ca.sum1((dynamics.map(N + 1)(Q, V, A) * V) ** 2)
    middles = ca.sum1((dynamics.map(N)(qm, vm, am) * vm) ** 2)
    f3 = h / 6 * (ca.sum2(nodes[:, :-1] + nodes[:, 1:]) + 4 * ca.sum2(middles))
    goal = tool(Q[:, -1]) - ca.DM(problem.goal)
    clear = ca.vertcat(ca.vec(clearance.map(N + 1)(Q)), ca.vec(clearance.map(N)(qm)))
    g = ca.vertcat(ca.vec(position), ca.vec(rate), goal, clear)
    equalities = 2 * n * N + 3
    x = ca.vertcat(ca.vec(Q), ca.vec(V), ca.vec(A))
    solver = ca.nlpsol("power_bound", "ipopt", {"x": x, "p": duration, "f": f3, "g": g}, {
        "ipopt.tol": options.tolerance, "ipopt.max_iter": options.max_iterations, "ipopt.print_level": 0,
        "print_time": False, "ipopt.sb": "yes", "expand": False})
    lower, upper = problem.scene.joint_limits.T  # (n, 2): each joint's range
    lbx = np.concatenate([np.tile(lower, N + 1), np.full(2 * n * (N + 1), -np.inf)])
    ubx = np.concatenate([np.tile(upper, N + 1), np.full(2 * n * (N + 1), np.inf)])
    lbx[:n] = ubx[:n] = problem.start
    rates = n * (N + 1)
    lbx[rates:rates + n] = ubx[rates:rates + n] = 0.0  # at rest at both ends
    lbx[2 * rates - n:2 * rates] = ubx[2 * rates - n:2 * rates] = 0.0
    lbg = np.concatenate([np.zeros(equalities), np.zeros(clear.shape[0])])
    ubg = np.concatenate([np.zeros(equalities), np.full(clear.shape[0], np.inf)])

    def unpack(values) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        values = np.asarray(values, dtype=float).ravel()
        return tuple(values[k * rates:(k + 1) * rates].reshape(N + 1, n) for k in range(3))

    return solver, (lbx, ubx, lbg, ubg), unpack


def _guess(spline: JointSpline, duration: float, intervals: int) -> np.ndarray:
    """A motion's nodes on ``intervals`` intervals, as the program's x (Q, V, A column-major)."""
    state = spline.sample(np.linspace(0.0, duration, intervals + 1))
    return np.concatenate([state.q.ravel(), state.qd.ravel(), state.qdd.ravel()])  # node after node


def _starts(problem: Problem, duration: float, options: CollocationOptions) -> list[JointSpline]:
    """The clamped cubic over T to each inverse-kinematics solution of the goal, then the same
    with a via point moved at random (``options.seed``), until ``options.starts``."""
    finals = problem.goal_configurations(problem.goal, problem.goal_rotation, [problem.initial_x[-problem.dof:]])
    rng = np.random.default_rng(options.seed)
    splines = []
    lower, upper = problem.scene.joint_limits.T
    for k in range(options.starts):
        final = finals[k % len(finals)]
        middle = (problem.start + final) / 2
        if k >= len(finals):
            middle = np.clip(middle + rng.normal(0.0, 0.3, problem.dof) * (upper - lower) / 2, lower, upper)
        times = np.array([0.0, duration / 2, duration])
        splines.append(JointSpline(times, np.vstack([problem.start, middle, final])))
    return splines


class PowerBoundSolver:
    """The bound of one problem at any duration: its two programs built once (a few seconds each)."""

    def __init__(self, problem: Problem, options: CollocationOptions | None = None) -> None:
        self.problem, self.options = problem, options or CollocationOptions()
        if problem.goal_rotation is not None:
            raise ValueError("bound: position goals only")
        functions = (inverse_dynamics_function(problem.evaluator.model, problem.scenario.gravity),
                     _tool_function(problem), _clearance_function(problem))
        self.dynamics = functions[0]
        self.coarse = _program(problem, self.options.intervals // 2, self.options, functions)
        self.fine = _program(problem, self.options.intervals, self.options, functions)

    @staticmethod
    def _solve(program, guess: np.ndarray, duration: float) -> tuple[float, np.ndarray] | None:
        solver, (lbx, ubx, lbg, ubg), _ = program
        solution = solver(x0=guess, p=duration, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        if not solver.stats()["success"]:
            return None
        return float(solution["f"]), np.asarray(solution["x"]).ravel()

    def solve(self, duration: float) -> PowerBound:
        """The least f3 at ``duration`` (see the module).

        Raises:
            ValueError: If the duration is not a positive finite number.
            RuntimeError: If no start converges, or the refinement does not.
        """
        if not (np.isfinite(duration) and duration > 0):
            raise ValueError(f"duration: a positive number of seconds, got {duration!r}")
        started, options = time.perf_counter(), self.options
        coarse, fine = options.intervals // 2, options.intervals
        results = [result for spline in _starts(self.problem, duration, options)
                   if (result := self._solve(self.coarse, _guess(spline, duration, coarse), duration)) is not None]
        if not results:
            raise RuntimeError(f"bound: IPOPT solved none of the {options.starts} starts at T = {duration} s")
        f3_coarse, best = min(results, key=lambda result: result[0])
        times, fine_times = np.linspace(0.0, duration, coarse + 1), np.linspace(0.0, duration, fine + 1)
        guess = np.concatenate([np.column_stack([np.interp(fine_times, times, column) for column in part.T]).ravel()
                                for part in self.coarse[2](best)])
        refined = self._solve(self.fine, guess, duration)
        if refined is None:
            raise RuntimeError(f"bound: IPOPT did not converge on {fine} intervals at T = {duration} s")
        q, qd, qdd = self.fine[2](refined[1])
        torque = np.asarray(self.dynamics.map(fine + 1)(q.T, qd.T, qdd.T)).T
        f3 = 2.0 * refined[0] - f3_coarse
        return PowerBound(duration, f3, refined[0], f3_coarse, abs(refined[0] - f3_coarse) / f3, fine,
                          len(results), fine_times, q, qd, qdd, torque, time.perf_counter() - started,
                          sorted(value for value, _ in results))

