"""The viapoint problem: robots, scene, spline, criteria, scenarios and the environment.

Sub-packages, each importing only those before it: ``robot`` (descriptions, the
rigid-body tree, capsules, the PyBullet scene), ``core`` (the compiled evaluation
and its adjoint), ``problem`` (scenarios, design layout, criteria, verdict,
``Problem``), ``envs`` (the gymnasium face) and ``motion`` (retime, simulate,
render, animate, figures).  The names below are the public surface.
"""

from viapoint.env.core.threads import kernel_threads, set_kernel_threads
from viapoint.env.envs.registration import ENV_IDS, make_vec, register_envs
from viapoint.env.problem.criteria import CRITERIA, INFEASIBLE_COST
from viapoint.env.problem.evaluation import Evaluation
from viapoint.env.problem.layout import DesignLayout
from viapoint.env.problem.problem import DEFAULT_WEIGHTS, Problem
from viapoint.env.problem.scenario import Scenario, ScenarioError, list_scenarios, load_scenario, parse_scenario
from viapoint.env.problem.spline import JointSpline, SampledMotion
from viapoint.env.robot.robots import CATALOGUE, DHRobot, RobotSpec, URDFRobot, get_robot
from viapoint.env.robot.scene import Obstacle, Scene

register_envs()

__all__ = [
    "CATALOGUE",
    "CRITERIA",
    "DEFAULT_WEIGHTS",
    "ENV_IDS",
    "INFEASIBLE_COST",
    "DHRobot",
    "DesignLayout",
    "Evaluation",
    "JointSpline",
    "Obstacle",
    "Problem",
    "RobotSpec",
    "SampledMotion",
    "Scenario",
    "ScenarioError",
    "Scene",
    "URDFRobot",
    "get_robot",
    "kernel_threads",
    "list_scenarios",
    "load_scenario",
    "make_vec",
    "parse_scenario",
    "register_envs",
    "set_kernel_threads",
]
