"""The job schema: what defines one optimisation job (``SolveRequest``), shared by the CLI,
the sweep runner and the job service; ``solve`` runs it."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, WithJsonSchema, field_validator

from viapoint.env import CRITERIA, Problem, Scenario, list_scenarios, load_scenario, parse_scenario
from viapoint.optimizers.registry import DEFAULT_OPTIMIZER, optimizer_spec, validate_options

__all__ = ["OptimizerChoice", "SolveRequest"]


class OptimizerChoice(BaseModel):
    """An optimiser by name with its options."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    name: str = DEFAULT_OPTIMIZER
    options: dict[str, Any] = Field(default_factory=dict)

    @field_validator("name")
    @classmethod
    def _known(cls, value: str) -> str:
        optimizer_spec(value)
        return value

    def model_post_init(self, _context: Any) -> None:
        validate_options(self.name, self.options)


class SolveRequest(BaseModel):
    """Everything that defines one job; equal requests give equal results."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    scenario: Annotated[str, WithJsonSchema({"type": "string", "enum": list_scenarios()})] | dict[str, Any] = Field(
        description="a shipped scenario's name or an inline definition")
    variant: str | None = Field(None, description="one of the scenario's variants (GET /scenarios lists them)")
    label: str | None = Field(None, max_length=200, description="name reported as the result's variant")
    weights: dict[str, Annotated[float, Field(ge=0, allow_inf_nan=False)]] | None = None
    via_points: int | None = Field(None, ge=0, le=20, strict=True)
    samples: int | None = Field(None, ge=3, le=2000, strict=True)
    final: Literal["on-goal", "free"] = Field("on-goal", description="final configuration moved onto the goal's "
                                              "IK set before evaluation (on-goal), or used as it is (free)")
    optimizer: OptimizerChoice = Field(default_factory=OptimizerChoice)
    seed: int = Field(0, ge=0, le=2**31 - 1, strict=True)
    budget: int | None = Field(None, ge=1, le=1_000_000, strict=True, description="evaluations; default per optimizer")

    @field_validator("weights")
    @classmethod
    def _known_criteria(cls, value: dict[str, float] | None) -> dict[str, float] | None:
        if value is not None:
            unknown = sorted(set(value) - set(CRITERIA))
            if unknown:
                raise ValueError(f"unknown criterion {unknown[0]!r}; choose from {list(CRITERIA)}")
        return value

    @property
    def scenario_name(self) -> str:
        """A short name of the scenario: a shipped one's, a file's stem or an inline one's ``name``."""
        if isinstance(self.scenario, dict):
            return str(self.scenario.get("name", "inline"))
        return Path(self.scenario).stem

    def load_scenario(self) -> Scenario:
        if isinstance(self.scenario, str):
            return load_scenario(self.scenario)
        return parse_scenario(self.scenario, "scenario")

    @property
    def problem_via_points(self) -> int | None:
        """The request's via points, or where it names none, the ones its method wants (a peer's)."""
        return self.via_points if self.via_points is not None else optimizer_spec(self.optimizer.name).via_points

    def problem_key(self, scenario: Scenario | None = None) -> str:
        """What defines the job's problem (the scenario's content, not its name: a file edited
        between two jobs is another problem), as one string: equal keys, equal problems."""
        scenario = scenario or self.load_scenario()
        fields = self.model_dump(mode="json", include={"variant", "weights", "samples", "final"})
        fields["via_points"] = self.problem_via_points
        return scenario.model_dump_json() + json.dumps(fields, sort_keys=True)

    def problem(self, scenario: Scenario | None = None) -> Problem:
        """The job's problem, its kernels warmed up (``Problem.warm_up``: part of the set-up)."""
        problem = Problem(
            scenario or self.load_scenario(),
            variant=self.variant,
            weights=self.weights,
            via_points=self.problem_via_points,
            samples=self.samples,
            final=self.final,
        )
        problem.warm_up()
        return problem
