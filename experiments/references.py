"""A suite's best-known references: each instance's lowest feasible objective, the run that found
it and its plan, so that a reference can be checked against the problem as it is today.

A reference is a target only while some plan reaches it.  When the cost changes (a new term, a
new projection, new scale references), an old objective may name a plan that no longer costs
that, and a target no run can reach, or one too easily reached, would stay in the file.  So each
reference keeps its plan's design vector (``design_vector``, physical units, as evaluated), and
``check_references`` evaluates it again: ``reproduced`` where it still costs its objective (to
``REPRODUCED_TOLERANCE``) and passes the verdict, ``changed`` or ``infeasible`` where it does
not, ``unverifiable`` where the file holds no plan for it (references kept before plans were).
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from viapoint.experiments.suite import SUITES, SuiteConfig, instances

__all__ = [
    "REPRODUCED_TOLERANCE",
    "ReferenceCheck",
    "best_known",
    "check_references",
    "load_references",
    "references_path",
    "update_references",
]

#: Relative difference between a reference and its plan's objective today that still counts as
#: the same (evaluation is deterministic; the projection of a projected plan moves it by ulps).
REPRODUCED_TOLERANCE = 1e-9


def references_path(suite_name_or_path: str | Path) -> Path:
    """A suite's references file: beside its YAML (``default.yaml`` -> ``default.references.json``)."""
    path = Path(suite_name_or_path)
    return path.with_suffix(".references.json") if path.is_file() else SUITES / f"{suite_name_or_path}.references.json"


def load_references(path: Path) -> dict[str, dict]:
    """``{instance: {"objective": f, "run": {...}, "design_vector": [...]}}``; empty when there is
    no file yet."""
    if not path.is_file():
        return {}
    return json.loads(path.read_text())["instances"]


def update_references(path: Path, suite: SuiteConfig, results: list[dict]) -> int:
    """Keep, per instance, the lowest objective of a feasible result, with its run and plan;
    returns how many instances improved."""
    references = load_references(path)
    improved = set()
    for result in results:
        name, objective = result["variant"], float(result["objective"])
        if not result["feasible"] or objective >= references.get(name, {}).get("objective", np.inf):
            continue
        request = result["request"]
        references[name] = {"objective": objective, "run": {
            "optimizer": request["optimizer"], "seed": request["seed"], "budget": request["budget"],
            "evaluations": result["evaluations"], "viapoint": result["versions"].get("viapoint"),
            "found": time.strftime("%Y-%m-%d")}, "design_vector": list(result["design_vector"])}
        improved.add(name)
    write_references(path, suite, references)
    return len(improved)


def write_references(path: Path, suite: SuiteConfig, references: dict[str, dict]) -> None:
    """The references file, replaced at once (never half written)."""
    document = {"suite": suite.name, "note": "best feasible objective per instance by any run so far, with the "
                "run and its plan; viapoint benchmark --update-references adds a run's, --check-references "
                "evaluates the plans again", "instances": dict(sorted(references.items()))}
    temporary = path.with_suffix(".tmp")
    temporary.write_text(json.dumps(document, indent=1) + "\n")
    os.replace(temporary, path)


def best_known(references: dict[str, dict], results: list[dict]) -> dict[str, float]:
    """f_best per instance: the reference or the runs' best feasible objective, the lower."""
    best = {name: float(entry["objective"]) for name, entry in references.items()}
    for result in results:
        if result["feasible"]:
            best[result["variant"]] = min(best.get(result["variant"], np.inf), float(result["objective"]))
    return best


@dataclass(frozen=True)
class ReferenceCheck:
    """One reference evaluated again: its ``status`` (``reproduced``, ``changed``, ``infeasible``
    or ``unverifiable``), the objective on file and its plan's today (nan without a plan)."""

    instance: str
    status: str
    objective: float
    today: float


def check_references(suite: SuiteConfig, references: dict[str, dict]) -> list[ReferenceCheck]:
    """Each reference of ``suite``'s instances, its plan evaluated on the instance as it is
    today (the cost grid's objective and the dense-grid verdict), in the suite's order."""
    checks = []
    for instance in instances(suite):
        entry = references.get(instance.name)
        if entry is None:
            continue
        objective, plan = float(entry["objective"]), entry.get("design_vector")
        if plan is None:
            checks.append(ReferenceCheck(instance.name, "unverifiable", objective, float("nan")))
            continue
        with instance.problem() as problem:
            x = np.asarray(plan, dtype=float)
            evaluation = problem.evaluate(x)
            feasible = problem.judge(problem.report(x), evaluation).feasible
        today = float(evaluation.objective)
        same = abs(today - objective) <= REPRODUCED_TOLERANCE * max(abs(objective), 1.0)
        status = "infeasible" if not feasible else "reproduced" if same else "changed"
        checks.append(ReferenceCheck(instance.name, status, objective, today))
    return checks
