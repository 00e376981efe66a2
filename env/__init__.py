"""The viapoint problem: robots, scene, spline, criteria, scenarios and the environment."""

from env.criteria import CRITERIA, INFEASIBLE_COST
from env.layout import DesignLayout
from env.problem import DEFAULT_WEIGHTS, Evaluation, Problem
from env.registration import ENV_IDS, make_vec, register_envs
from env.robots import CATALOGUE, DHRobot, URDFRobot, get_robot
from env.scenario import Scenario, ScenarioError, list_scenarios, load_scenario, parse_scenario
from env.scene import Obstacle, Scene
from env.spline import JointSpline, SampledMotion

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
