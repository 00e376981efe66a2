"""Drake's KinematicTrajectoryOptimization as a peer: ``drake:kto`` minimises a motion's duration.

The motion is a cubic B-spline in joint space (``control_points`` of them) over a duration
T, from the problem's start to its final configuration (``ompl.goal_configuration``, the
same one the OMPL peers head for), at rest at both ends, inside the joint box, under the
arm's velocity and acceleration limits (B-spline bounds that hold at every instant), and
at least ``margin_m`` from every obstacle at ``collision_samples`` instants of the path
(Drake's ``MinimumDistanceLowerBoundConstraint`` on viapoint's own shapes,
``drake_scene``). The cost is T plus ``path_length_weight`` times the path length. As
Drake's examples do, it is solved twice with SNOPT: first without the obstacles, from the
problem's initial trajectory (every method's start), then with them, from the first answer.

Its answer becomes a viapoint plan as the other peers' does (``motion.timed_design``): the
problem's spline through the B-spline's states at equally spaced instants, slowed until
every limit holds (the torque, jerk and torque-rate limits are not Drake's constraints).
The ``drake`` wheel is the ``peers`` extra; the run is deterministic (SNOPT has no seed).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from viapoint.env import Problem
from viapoint.optimizers.objective import Objective
from viapoint.optimizers.peers.drake_scene import DrakeScene, drake_scene
from viapoint.optimizers.peers.motion import timed_design
from viapoint.optimizers.peers.ompl import goal_configuration

__all__ = ["DRAKE_PLANNERS", "PREFIX", "DrakeOptions", "check_drake", "plan_kto", "run_drake"]

PREFIX = "drake:"
DRAKE_PLANNERS = ("kto",)
#: The B-spline's order (cubic).
_ORDER = 4
#: Solves that add the distance bound where a dense check of the answer finds it broken.
REFINEMENTS = 3
#: Instants of that check, along the path.
DENSE_CHECK = 400
#: Pairs farther than the bound by more than this (m) do not enter Drake's distance constraint.
INFLUENCE_M = 0.05


class DrakeOptions(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)
    control_points: int = Field(16, ge=_ORDER, le=100, description="the B-spline's control points")
    collision_samples: int = Field(50, ge=2, le=1000, description="instants of the path held off the obstacles")
    margin_m: float = Field(0.005, ge=0, le=0.5, description="the distance kept from every obstacle at "
                            "those instants (m), beyond the shapes' own rounding")
    path_length_weight: float = Field(0.0, ge=0, le=100, description="the path length's weight beside the "
                                      "duration's (1 s per rad)")
    major_iterations: int = Field(1000, ge=1, le=100000, description="SNOPT's major iterations, each solve")
    time_limit_s: float = Field(60.0, gt=0, le=3600, description="SNOPT's time, each solve")


def check_drake(name: str) -> str:
    """``name`` if it is ``drake:`` and one of ``DRAKE_PLANNERS`` and the wheel is there; ValueError otherwise."""
    if name[len(PREFIX):] not in DRAKE_PLANNERS:
        raise ValueError(f"optimizer: {name!r}: Drake planners offered: {', '.join(DRAKE_PLANNERS)}")
    try:
        import pydrake  # noqa: F401
    except ImportError:
        raise ValueError("optimizer: drake:* needs Drake: pip install 'viapoint[peers]'") from None
    return name


def _guess(problem: Problem, scene: DrakeScene, trajopt, x0: np.ndarray):
    """The B-spline whose control points sit on the initial trajectory at their Greville abscissae."""
    from pydrake.math import BsplineBasis
    from pydrake.trajectories import BsplineTrajectory

    duration = problem.layout.split(x0)[2]
    knots = np.asarray(trajopt.basis().knots())
    greville = np.array([knots[i + 1:i + _ORDER].mean() for i in range(trajopt.num_control_points())])
    states = scene.to_plant(problem.spline(x0).sample(greville * duration).q)
    return BsplineTrajectory(BsplineBasis(_ORDER, knots * duration), [row[:, None] for row in states])


def _solve(prog, options: DrakeOptions):
    from pydrake.solvers import SnoptSolver, SolverOptions

    solver_options = SolverOptions()
    solver_options.SetOption(SnoptSolver.id(), "Major iterations limit", options.major_iterations)
    solver_options.SetOption(SnoptSolver.id(), "Time limit", options.time_limit_s)
    solver_options.SetOption(SnoptSolver.id(), "Iterations limit", 1000000)
    return SnoptSolver().Solve(prog, None, solver_options)


def plan_kto(problem: Problem, options: DrakeOptions) -> tuple[Callable | None, np.ndarray | None, str]:
    """KTO's motion (``t -> states`` in the problem's joint order, with its ``duration_s``) or
    None, the configuration it ends at, and Drake's word on how it went."""
    goal = goal_configuration(problem)
    if goal is None:
        return None, None, "kto: no collision-free inverse-kinematics solution of the goal"
    scene = drake_scene(problem)
    trajopt = _program(problem, scene, goal, options)
    result = _solve(trajopt.get_mutable_prog(), options)
    if problem.scene.obstacles and result.is_success():
        result = _avoid(problem, scene, trajopt, result, goal, options)
    word = f"kto: SNOPT {result.get_solution_result().name} (exit {result.get_solver_details().info})"
    if not result.is_success():
        return None, goal, word
    return _in_problem_order(scene, trajopt.ReconstructTrajectory(result)), goal, word


def _program(problem: Problem, scene: DrakeScene, goal: np.ndarray, options: DrakeOptions):
    """KTO without the obstacles: least duration from rest at the start to rest at ``goal``,
    inside the joint box and the velocity and acceleration limits, from the initial trajectory."""
    from pydrake.planning import KinematicTrajectoryOptimization

    n, limits = problem.dof, problem.actuator_limits
    trajopt = KinematicTrajectoryOptimization(n, options.control_points, _ORDER)
    trajopt.AddDurationCost(1.0)
    if options.path_length_weight > 0:
        trajopt.AddPathLengthCost(options.path_length_weight)
    box = scene.to_plant(problem.limits.T)
    trajopt.AddPositionBounds(box[0], box[1])
    for name, add in (("velocity", trajopt.AddVelocityBounds), ("acceleration", trajopt.AddAccelerationBounds)):
        if limits[name] is not None:
            bound = scene.to_plant(np.asarray(limits[name], dtype=float))
            add(-bound, bound)
    trajopt.AddDurationConstraint(*problem.duration_range)
    rest = np.zeros(n)
    for s, q in ((0.0, problem.start), (1.0, goal)):
        q = scene.to_plant(q)
        trajopt.AddPathPositionConstraint(q, q, s)
        trajopt.AddPathVelocityConstraint(rest, rest, s)
    x0 = problem.initial_x.copy()
    x0[-n:] = goal
    trajopt.SetInitialGuess(_guess(problem, scene, trajopt, x0))
    return trajopt


def _avoid(problem: Problem, scene: DrakeScene, trajopt, result, goal: np.ndarray, options: DrakeOptions):
    """Solve again with the obstacles, from the obstacle-free answer: the distance bound held at
    ``collision_samples`` instants, then, in up to ``REFINEMENTS`` more solves, also at the
    instants of a dense check where the answer comes closer than the bound."""
    from pydrake.multibody.inverse_kinematics import MinimumDistanceLowerBoundConstraint

    prog = trajopt.get_mutable_prog()
    ends = min(scene.distances(problem.start).min(), scene.distances(goal).min())
    keep = min(options.margin_m, 0.5 * max(ends, 0.0))  # a grasp starts or ends closer than the margin
    distance = MinimumDistanceLowerBoundConstraint(scene.plant, scene.rounding + keep, scene.plant_context,
                                                   None, INFLUENCE_M)
    instants = np.linspace(0.0, 1.0, options.collision_samples)[1:-1]  # the ends are given
    for _ in range(REFINEMENTS + 1):
        for s in instants:
            trajopt.AddPathPositionConstraint(distance, float(s))
        prog.SetInitialGuessForAllVariables(result.GetSolution())
        result = _solve(prog, options)
        if not result.is_success():
            return result
        path = _in_problem_order(scene, trajopt.ReconstructTrajectory(result))
        dense = np.linspace(0.0, 1.0, DENSE_CHECK)
        close = np.array([scene.distances(q).min() for q in path(dense * path.duration_s)]) < keep
        close[[0, -1]] = False
        if not close.any():
            return result
        instants = dense[close]
    return result


def _in_problem_order(scene: DrakeScene, trajectory) -> Callable[[np.ndarray], np.ndarray]:
    """A callable t -> (len(t), n) states of ``trajectory`` in the problem's joint order, t from its
    start, with its duration."""
    start = trajectory.start_time()

    def state(t: np.ndarray) -> np.ndarray:
        return scene.from_plant(trajectory.vector_values(list(start + np.atleast_1d(t))).T)

    state.duration_s = float(trajectory.end_time() - trajectory.start_time())
    return state


def run_drake(name: str, objective: Objective, z0: np.ndarray, options: DrakeOptions, seed: int) -> str:
    """Optimise with KTO: its motion is the run's answer (``Objective.adopt``); without one, the
    answer is the start (the initial trajectory) and the message says why."""
    problem = objective.problem
    started = time.perf_counter()
    state, goal, message = plan_kto(problem, options)
    planned = time.perf_counter() - started
    if state is None:
        return message
    try:
        motion = timed_design(problem, state.duration_s, state, goal)
        z = problem.layout.encode(motion.x)
    except ValueError as error:  # the plan leaves the design box
        return f"{message} in {planned:.2f} s, but no plan: {error}"
    return objective.adopt(z, f"{message} in {planned:.2f} s; a motion of {state.duration_s:.3f} s, "
                              f"{100 * (motion.spline_stretch - 1):.1f} % slower as the spline")
