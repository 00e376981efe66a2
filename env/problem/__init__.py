"""The problem: scenarios, the design layout, the criteria, the verdict and ``Problem``."""

from viapoint.env.problem.criteria import CRITERIA, INFEASIBLE_COST
from viapoint.env.problem.evaluation import BatchEvaluation, Evaluation, column_row
from viapoint.env.problem.layout import DesignLayout
from viapoint.env.problem.problem import DEFAULT_WEIGHTS, Problem
from viapoint.env.problem.scenario import Scenario, ScenarioError, list_scenarios, load_scenario, parse_scenario
from viapoint.env.problem.spline import JointSpline, SampledMotion
from viapoint.env.problem.verdict import Verdict

__all__ = [
    "CRITERIA",
    "DEFAULT_WEIGHTS",
    "INFEASIBLE_COST",
    "BatchEvaluation",
    "DesignLayout",
    "Evaluation",
    "JointSpline",
    "Problem",
    "SampledMotion",
    "Scenario",
    "ScenarioError",
    "Verdict",
    "column_row",
    "list_scenarios",
    "load_scenario",
    "parse_scenario",
]
