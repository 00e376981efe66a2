"""The viapoint problem: robots, scene, spline, criteria, scenarios and the environment."""

from viapoint.env.criteria import CRITERIA, INFEASIBLE_COST
from viapoint.env.layout import DesignLayout
from viapoint.env.problem import DEFAULT_WEIGHTS, Evaluation, Problem
from viapoint.env.registration import ENV_IDS, make_vec, register_envs
from viapoint.env.robots import CATALOGUE, DHRobot, URDFRobot, get_robot
from viapoint.env.scenario import Scenario, ScenarioError, list_scenarios, load_scenario, parse_scenario
from viapoint.env.scene import Obstacle, Scene
from viapoint.env.spline import JointSpline, SampledMotion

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
    "SampledMotion",
    "Scenario",
    "ScenarioError",
    "Scene",
    "URDFRobot",
    "get_robot",
    "list_scenarios",
    "load_scenario",
    "make_vec",
    "parse_scenario",
    "register_envs",
]
