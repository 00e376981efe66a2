"""Sweep configs: scenarios × variants × optimisers × seeds, validated field by field.

A variant names one of a scenario's own variants, or gives weights and a via-point
count.  A weight given as a list expands into one variant per value (the product
over all listed weights), which is how a weight sweep — a Pareto front — is written.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator, model_validator

from viapoint.env import CRITERIA, ScenarioError, list_scenarios, load_scenario
from viapoint.env.problem.validation import read_yaml, validate_mapping
from viapoint.experiments.optimal_control import BoundRequest
from viapoint.optimizers import OptimizerChoice, SolveRequest, optimizer_spec
from viapoint.optimizers.front import FrontRequest, duration_grid

__all__ = ["ConfigError", "FrontSpec", "Job", "OptimalControlSpec", "SweepConfig", "SweepVariant", "load_config",
           "parse_config"]

Weight = Annotated[float, Field(ge=0, allow_inf_nan=False)]


class ConfigError(ValueError):
    """A sweep config that cannot run; the message names the field and the reason."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class OptimalControlSpec(_Strict):
    """How the sweep's optimal-control bound is computed (``viapoint bound``'s collocation)."""

    intervals: int | dict[str, int] = Field(
        200, description="collocation intervals N (even, 8-4000; N / 2 estimates the error), or N per scenario")
    starts: int = Field(2, ge=1, le=16, description="starting motions tried")

    @field_validator("intervals")
    @classmethod
    def _even(cls, value: int | dict[str, int]) -> int | dict[str, int]:
        for count in value.values() if isinstance(value, dict) else [value]:
            if not (8 <= count <= 4000 and count % 2 == 0):
                raise ValueError(f"an even number of intervals from 8 to 4000, got {count}")
        return value

    def intervals_for(self, scenario: str) -> int:
        if isinstance(self.intervals, int):
            return self.intervals
        if scenario not in self.intervals:
            raise ValueError(f"optimal_control: intervals: no count for scenario {scenario!r}")
        return self.intervals[scenario]


class FrontSpec(_Strict):
    """An epsilon-constraint front: T held at each of ``points`` durations (evenly spaced in
    log T from the scenario's shortest duration to ``longest`` x its reference duration)
    and the cost minimised at each, warm-started from its neighbour."""

    points: int = Field(10, ge=2, le=64, description="durations on the grid")
    longest: float = Field(2.0, gt=0, le=100, allow_inf_nan=False, description="longest duration / T_ref")
    restarts: int = Field(1, ge=0, le=16, description="extra starts per point (perturbed warm starts)")
    seeded_from: int | None = Field(None, ge=1, le=19,
                                    description="the via-point count whose front seeds each point (default m - 1)")
    optimal_control: OptimalControlSpec | None = Field(
        None, description="the optimal-control optimum of f3 at each duration beside the front (needs casadi)")


class SweepVariant(_Strict):
    name: str = Field(min_length=1)
    weights: dict[str, Weight | list[Weight]] | None = None
    via_points: int | None = Field(None, ge=0, le=20)
    front: FrontSpec | None = Field(None, description="an epsilon-constraint front instead of one solve per job")
    optimizers: list[OptimizerChoice] | None = Field(
        None, min_length=1, max_length=16, description="the optimisers of this variant (default: the sweep's)")
    scenarios: list[str] | None = Field(
        None, min_length=1, max_length=32,
        description="the sweep's scenarios this variant runs on (default: all of them)")

    @model_validator(mode="after")
    def _front_has_fixed_weights(self) -> SweepVariant:
        if self.front is not None and self.front.seeded_from is not None and not (
                self.via_points or 1) > self.front.seeded_from:
            raise ValueError(f"front: seeded_from {self.front.seeded_from} must be below the variant's via points "
                             f"({self.via_points or 1})")
        if self.front is not None:
            if self.weights is None:
                raise ValueError("front: needs the weights of the cost held at each duration")
            listed = [k for k, v in self.weights.items() if isinstance(v, list)]
            if listed:
                raise ValueError(f"front: the weights are fixed along a front, {listed[0]!r} is a list")
        return self

    @field_validator("weights")
    @classmethod
    def _known_criteria(cls, value):
        if value is None:
            return value
        unknown = sorted(set(value) - set(CRITERIA))
        if unknown:
            raise ValueError(f"unknown criterion {unknown[0]!r}; choose from {list(CRITERIA)}")
        for name, entry in value.items():
            if isinstance(entry, list) and not entry:
                raise ValueError(f"{name}: an empty list of weights")
        return value

    def count(self) -> int:
        """How many concrete variants ``expand`` gives, without expanding."""
        sizes = [len(v) for v in (self.weights or {}).values() if isinstance(v, list)]
        return math.prod(sizes) if sizes else 1

    def longest_list(self) -> int:
        return max([len(v) for v in (self.weights or {}).values() if isinstance(v, list)], default=1)

    def expand(self) -> list[tuple[str, dict[str, float] | None, int | None]]:
        """(label, weights, via points) per concrete variant."""
        if self.weights is None:
            return [(self.name, None, self.via_points)]
        listed = {k: v for k, v in self.weights.items() if isinstance(v, list)}
        fixed = {k: v for k, v in self.weights.items() if not isinstance(v, list)}
        if not listed:
            return [(self.name, dict(fixed), self.via_points)]
        out = []
        for values in itertools.product(*listed.values()):
            chosen = dict(zip(listed, values, strict=True))
            label = self.name + "-" + "-".join(f"{k}{v:g}" for k, v in chosen.items())
            out.append((label, {**fixed, **chosen}, self.via_points))
        return out


class SweepConfig(_Strict):
    """A sweep: every scenario × variant × optimiser × seed is one job (a variant may name the
    scenarios it runs on, so that scenarios with different variants share one sweep)."""

    name: str = Field(min_length=1)
    description: str = ""
    scenarios: list[str] = Field(min_length=1, max_length=32)
    variants: list[SweepVariant] = Field(min_length=1, max_length=64)
    optimizers: list[OptimizerChoice] = Field(min_length=1, max_length=16)
    seeds: int = Field(1, ge=1, le=100, description="seeds 0..seeds-1 (deterministic optimisers run once)")
    samples: int | None = Field(None, ge=3, le=2000)
    budget: int | None = Field(None, ge=1, le=1_000_000, description="evaluations per job (default per optimizer)")
    final: Literal["on-goal", "free"] = Field("on-goal", description="how the final configuration enters")
    compare_with: Literal["study"] | None = Field(None, description="'study' adds the study's reported figures")

    @field_validator("scenarios")
    @classmethod
    def _known_scenarios(cls, value: list[str], info: ValidationInfo) -> list[str]:
        shipped_only = bool((info.context or {}).get("shipped_only"))
        for name in value:
            if shipped_only and name not in list_scenarios():
                # a service reads no files: only the scenarios it ships
                raise ValueError(f"unknown scenario {name!r}; choose from {list_scenarios()}")
            try:
                load_scenario(name)
            except ScenarioError:
                raise ValueError(f"unknown scenario {name!r}; choose from {list_scenarios()}") from None
        return value

    @model_validator(mode="after")
    def _variants_exist(self, info: ValidationInfo) -> SweepConfig:
        if (info.context or {}).get("shipped_only") and any(v.front is not None for v in self.variants):
            raise ValueError("front: epsilon-constraint fronts run with `viapoint sweep`, not as service batches")
        for variant in self.variants:
            strangers = [s for s in variant.scenarios or () if s not in self.scenarios]
            if strangers:
                raise ValueError(f"variant {variant.name!r}: scenarios: {strangers[0]!r} is not one of the "
                                 f"sweep's scenarios {self.scenarios}")
        idle = [s for s in self.scenarios if not any(s in (v.scenarios or self.scenarios) for v in self.variants)]
        if idle:
            raise ValueError(f"scenario {idle[0]!r}: no variant runs on it (each variant's scenarios leave it out)")
        for scenario, variant in self.problems():
            if variant.front is not None:
                try:
                    duration_grid(load_scenario(scenario), variant.front.points, variant.front.longest)
                    if variant.front.optimal_control is not None:
                        variant.front.optimal_control.intervals_for(scenario)
                except ValueError as error:
                    raise ValueError(f"variant {variant.name!r} on {scenario!r}: front: {error}") from None
            if variant.weights is None and variant.name not in load_scenario(scenario).variants:
                raise ValueError(f"variant {variant.name!r} gives no weights and is not a variant of {scenario!r}"
                                 " (a variant's scenarios may leave it out)")
        if self.job_count() > 2000:
            raise ValueError(f"{self.job_count()} jobs: a sweep may have at most 2000")
        return self

    def job_count(self) -> int:
        """How many jobs ``jobs`` makes, counted without making them."""
        def seeds(optimizers: list[OptimizerChoice]) -> int:
            return sum(self.seeds if optimizer_spec(o.name).stochastic else 1 for o in optimizers)

        solves = sum(v.count() * seeds(v.optimizers or self.optimizers) for _, v in self.problems())
        return solves + len(self.bound_requests())

    def problems(self) -> list[tuple[str, SweepVariant]]:
        """Every (scenario, variant) the sweep runs: the product, less the scenarios a variant leaves out."""
        return [(scenario, variant) for scenario, variant in itertools.product(self.scenarios, self.variants)
                if variant.scenarios is None or scenario in variant.scenarios]

    def bound_requests(self) -> list[BoundRequest]:
        """One optimal-control request per scenario (and scenario variant) whose fronts ask for
        it, over the union of those fronts' durations: computed once, beside every front."""
        wanted: dict[tuple, set[float]] = {}
        for scenario, variant in self.problems():
            spec = variant.front
            if spec is None or spec.optimal_control is None:
                continue
            own = variant.name if variant.weights is None else None
            key = (scenario, own, spec.optimal_control.intervals_for(scenario), spec.optimal_control.starts)
            wanted.setdefault(key, set()).update(duration_grid(load_scenario(scenario), spec.points, spec.longest))
        return [BoundRequest(scenario=scenario, variant=own, durations=sorted(durations), intervals=intervals,
                             starts=starts) for (scenario, own, intervals, starts), durations in wanted.items()]

    def jobs(self) -> list[Job]:
        out = [Job(request) for request in self.bound_requests()]  # first: the longest jobs start first
        for scenario, variant in self.problems():
            for optimizer in variant.optimizers or self.optimizers:
                out += self._variant_jobs(scenario, variant, optimizer)
        return out

    def _variant_jobs(self, scenario: str, variant: SweepVariant, optimizer: OptimizerChoice) -> list[Job]:
        out = []
        seeds = range(self.seeds) if optimizer_spec(optimizer.name).stochastic else range(1)
        for (label, weights, via_points), seed in itertools.product(variant.expand(), seeds):
            own = weights is None
            fields = dict(scenario=scenario, variant=label if own else None, label=label, weights=weights,
                          via_points=via_points, samples=self.samples, final=self.final, optimizer=optimizer,
                          seed=seed, budget=self.budget)
            spec = variant.front
            if spec is None:
                out.append(Job(SolveRequest(**fields)))
            else:
                durations = duration_grid(load_scenario(scenario), spec.points, spec.longest)
                out.append(Job(FrontRequest(**fields, durations=durations, restarts=spec.restarts,
                                            seeded_from=spec.seeded_from)))
        return out


class Job:
    """One sweep job: its request and a key that names its result file."""

    def __init__(self, request: SolveRequest | BoundRequest) -> None:
        self.request = request
        digest = hashlib.sha256(json.dumps(request.model_dump(), sort_keys=True).encode()).hexdigest()[:10]
        r = request
        if isinstance(r, BoundRequest):
            self.kind, self.title = "bound", f"{r.scenario} optimal control at {len(r.durations)} durations"
            self.key = f"{r.scenario}__optimal-control__{digest}".replace("/", "_")
            return
        self.kind = "front" if isinstance(request, FrontRequest) else "solve"
        self.title = f"{r.scenario_name} {r.label} {r.optimizer.name} s{r.seed}"
        self.key = f"{r.scenario_name}__{r.label}__{r.optimizer.name}__s{r.seed}__{digest}".replace("/", "_")

    def __repr__(self) -> str:
        return f"Job({self.key})"


def parse_config(data: Any, source: str = "config", *, shipped_only: bool = False) -> SweepConfig:
    """Validate a mapping as a sweep config; ConfigError names the bad fields (first line first).

    ``shipped_only`` refuses scenario paths (a service reads no files).
    """
    return validate_mapping(SweepConfig, data, source, ConfigError, context={"shipped_only": shipped_only})


def load_config(path: str | Path) -> SweepConfig:
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such config file")
    return parse_config(read_yaml(path, ConfigError), path.name)
