"""OMPL's planners as peers: ``ompl:NAME`` plans a collision-free path, simplifies it, times it.

The planner searches the joint box from the problem's start to its final configuration
(``goal_configuration``: the initial plan's, which every method starts from, or where that
collides, the nearest collision-free inverse-kinematics solution of the goal), with a state
validity checker on the geometry viapoint plans with (the hot path's shapes:
``TrajectoryEvaluator.distances`` > 0; like viapoint, it ignores self-contact) at OMPL's
motion resolution. The path is shortened by OMPL's ``PathSimplifier`` and made a plan by
``motion.peer_design`` (toppra, then the problem's spline). RRT-Connect stops at its first
path; the asymptotically optimal planners (RRT*, BIT*, ...) minimise path length for their
whole time limit.

The ``ompl`` wheel is the ``peers`` extra. OMPL seeds its one random generator once per
process: a run is reproducible from its seed in a fresh process only.
"""

from __future__ import annotations

import time

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from viapoint.env import Problem
from viapoint.optimizers.goals import clear_goal_configurations, collision_free, segment_clear
from viapoint.optimizers.objective import Objective
from viapoint.optimizers.peers.motion import peer_design

__all__ = ["OMPL_PLANNERS", "PREFIX", "OMPLOptions", "check_planner", "collision_free", "goal_configuration",
           "joint_space", "plan_path", "run_ompl"]

PREFIX = "ompl:"
#: The planners offered, and whether each is asymptotically optimal (it spends its whole time).
OMPL_PLANNERS = {"RRTConnect": False, "RRT": False, "KPIECE1": False, "RRTstar": True, "InformedRRTstar": True,
                 "BITstar": True, "AORRTC": True, "PRMstar": True}


class OMPLOptions(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)
    time_limit_s: float = Field(5.0, gt=0, le=600, description="the planner's time: RRT-Connect, RRT and "
                                "KPIECE stop at their first path, the asymptotically optimal ones use all of it")
    simplify_s: float = Field(1.0, ge=0, le=60, description="the path simplifier's time (0: none)")
    resolution: float = Field(0.001, gt=0, le=0.1, description="motion checks' spacing, a share of the "
                              "joint box's extent (OMPL's state validity checking resolution)")


def check_planner(name: str) -> str:
    """``name`` if it is ``ompl:`` and one of ``OMPL_PLANNERS`` and the wheel is there; ValueError otherwise."""
    planner = name[len(PREFIX):]
    if planner not in OMPL_PLANNERS:
        raise ValueError(f"optimizer: {name!r}: OMPL planners offered: {', '.join(sorted(OMPL_PLANNERS))}")
    try:
        import ompl  # noqa: F401
    except ImportError:
        raise ValueError("optimizer: ompl:* needs OMPL: pip install 'viapoint[peers]'") from None
    return name


def plan_path(problem: Problem, planner: str, options: OMPLOptions, seed: int) -> tuple[np.ndarray | None, str]:
    """OMPL's simplified path from the start to the problem's final configuration, (P, n), or
    None, with OMPL's word on how it went."""
    from ompl import base, geometric, util

    util.setLogLevel(util.LogLevel.LOG_NONE)  # its words come back in the message
    util.RNG.setSeed(seed + 1)  # OMPL refuses 0
    seeded = util.RNG.getSeed() == seed + 1
    n = problem.dof
    goal = goal_configuration(problem)
    if goal is None:
        return None, f"{planner}: no collision-free inverse-kinematics solution of the goal"
    space = joint_space(base, problem.limits)
    setup = geometric.SimpleSetup(space)

    poses = problem.obstacle_centres(), problem.obstacle_rotations()  # once: OMPL asks state by state

    def valid(state) -> bool:
        return bool(collision_free(problem, np.fromiter((state[i] for i in range(n)), float, n)[None], poses)[0])

    setup.setStateValidityChecker(valid)
    ends = space.allocState(), space.allocState()
    for state, q in zip(ends, (problem.start, goal), strict=True):
        for i in range(n):
            state[i] = float(q[i])
    setup.setStartAndGoalStates(*ends)
    information = setup.getSpaceInformation()
    information.setStateValidityCheckingResolution(options.resolution)
    if planner not in _PARTIAL_MOTIONS:
        validator = _batched_motions(base, information, space, problem, poses)  # held: C++ keeps a pointer
        information.setMotionValidator(validator)
    if OMPL_PLANNERS[planner]:
        setup.setOptimizationObjective(base.PathLengthOptimizationObjective(information))
    setup.setPlanner(getattr(geometric, planner)(information))
    status = setup.solve(options.time_limit_s)
    unseeded = "" if seeded else " (OMPL took its seed in this process's first run: not reproducible from it)"
    if not setup.haveExactSolutionPath():
        return None, f"{planner}: no path in {options.time_limit_s:g} s ({status}){unseeded}"
    if options.simplify_s > 0:
        setup.simplifySolution(options.simplify_s)
    path = setup.getSolutionPath()
    waypoints = np.array([[path.getState(k)[i] for i in range(n)] for k in range(path.getStateCount())])
    return waypoints, f"{planner}: a path of {len(waypoints)} waypoints ({status}){unseeded}"


def joint_space(base, limits: np.ndarray):
    """OMPL's real vector space over the joint box ``limits`` (n, 2)."""
    space = base.RealVectorStateSpace(len(limits))
    bounds = base.RealVectorBounds(len(limits))
    for i, (low, high) in enumerate(limits):
        bounds.setLow(i, float(low))
        bounds.setHigh(i, float(high))
    space.setBounds(bounds)
    return space


#: Planners that ask a motion check where a motion stops being valid, which a Python validator
#: cannot answer (OMPL's binding drops that overload's answer): they keep OMPL's own, state by state.
_PARTIAL_MOTIONS = {"KPIECE1"}


def _batched_motions(base, information, space, problem: Problem, poses: tuple[np.ndarray, np.ndarray]):
    """OMPL's discrete motion check (the motion's states at its valid-segment count, the end
    included) as ``goals.segment_clear``: one call of the hot path's kernels, coarse first."""
    n = problem.dof

    class BatchedMotions(base.MotionValidator):
        def checkMotion(self, s1, s2) -> bool:
            a = np.fromiter((s1[i] for i in range(n)), float, n)
            b = np.fromiter((s2[i] for i in range(n)), float, n)
            return segment_clear(problem, a, b, max(space.validSegmentCount(s1, s2), 1), poses)

    return BatchedMotions(information)


def goal_configuration(problem: Problem) -> np.ndarray | None:
    """The configuration a planner heads for: the initial plan's final one (every method's start)
    where it is collision-free, else the collision-free inverse-kinematics solution of the goal
    nearest the start; None where the solutions found all collide."""
    final = problem.initial_x[-problem.dof:]
    if collision_free(problem, final[None])[0]:
        return final
    free = clear_goal_configurations(problem, problem.start, [final])
    return free[0] if len(free) else None


def run_ompl(name: str, objective: Objective, z0: np.ndarray, options: OMPLOptions, seed: int) -> str:
    """Plan, simplify, time: the plan is the run's answer (``Objective.adopt``); without one, the
    answer is the start (the initial trajectory) and the message says why."""
    problem = objective.problem
    started = time.perf_counter()
    waypoints, message = plan_path(problem, name[len(PREFIX):], options, seed)
    planned = time.perf_counter() - started
    if waypoints is None:
        return message  # the answer stays the start, scored first by ``minimize``
    try:
        motion = peer_design(problem, waypoints)
        z = problem.layout.encode(motion.x)
    except ValueError as error:  # no timing keeps the limits, or the plan leaves the design box
        return f"{message} in {planned:.2f} s, but no plan: {error}"
    return objective.adopt(z, f"{message} in {planned:.2f} s; {motion.summary()}")
