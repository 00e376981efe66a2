"""The suite's references keep their plans, and each plan is evaluated again on the problem as it
is today: reproduced, changed, infeasible or (with no plan on file) unverifiable."""

from __future__ import annotations

import json

import numpy as np
import pytest

from viapoint.experiments.references import check_references, load_references, update_references
from viapoint.experiments.suite import instances, load_suite
from viapoint.optimizers import minimize

STUDY = "study/paper-two-link/test2/0"
ELBOW = "study/paper-elbow/test2/0"


def _result(instance: str, x: np.ndarray, objective: float, feasible: bool) -> dict:
    return {"variant": instance, "feasible": feasible, "objective": objective, "design_vector": list(x),
            "evaluations": 300, "versions": {"viapoint": "test"},
            "request": {"optimizer": {"name": "bfgs", "options": {}}, "seed": 0, "budget": 300}}


def test_a_reference_keeps_its_plan_and_its_plan_is_evaluated_again(tmp_path):
    suite = load_suite("default")
    by_name = {instance.name: instance for instance in instances(suite)}
    with by_name[STUDY].problem() as problem:
        result = minimize(problem, "bfgs", budget=300, seed=0)
        feasible = problem.judge(problem.report(result.x), problem.evaluate(result.x)).feasible
    assert feasible  # the study's two-link arm clears its obstacle in 300 evaluations
    with by_name[ELBOW].problem() as elbow:
        colliding, colliding_cost = elbow.initial_x, float(elbow.evaluate(elbow.initial_x).objective)
    path = tmp_path / "refs.json"
    assert update_references(path, suite, [_result(STUDY, result.x, result.objective, True)]) == 1
    references = load_references(path)
    np.testing.assert_array_equal(references[STUDY]["design_vector"], result.x)
    checks = {check.instance: check for check in check_references(suite, references)}
    assert checks[STUDY].status == "reproduced"
    assert checks[STUDY].today == pytest.approx(result.objective, rel=1e-9)

    document = json.loads(path.read_text())
    document["instances"][STUDY]["objective"] *= 0.9  # a cost that changed since
    document["instances"][ELBOW] = {"objective": colliding_cost, "run": {}, "design_vector": list(colliding)}
    document["instances"]["study/paper-elbow/test3/0"] = {"objective": 1.0, "run": {}}  # kept before plans were
    checks = {check.instance: check for check in check_references(suite, document["instances"])}
    assert checks[STUDY].status == "changed"
    assert checks[STUDY].today == pytest.approx(checks[STUDY].objective / 0.9, rel=1e-9)
    assert checks[ELBOW].status == "infeasible"  # the study's initial elbow motion hits its obstacle
    unplanned = checks["study/paper-elbow/test3/0"]
    assert unplanned.status == "unverifiable" and np.isnan(unplanned.today)
    assert list(checks) == [i.name for i in instances(suite) if i.name in checks]  # the suite's order
