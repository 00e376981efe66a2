"""Benchmark suites as data: problem families, and instances reproducible from (family, seed).

A family names scenarios and variants; with ``obstacle_spread``/``goal_spread`` each of its
``seeds`` instances moves the scenario's obstacles and goal by seeded offsets drawn as the
gymnasium environment draws them (``TaskSampler``: uniform in [-s, s] per axis, a goal
without an IK solution drawn again), and with ``obstacle_rotation_spread``/
``goal_orientation_spread`` (rad) turns its boxes, cylinders and pose goal likewise,
so that an instance is the same wherever and
whenever it is made.  An instance is an inline scenario: any sweep, the job service or
the gymnasium API can run it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from viapoint.env import Problem, load_scenario, parse_scenario
from viapoint.env.envs.tasks import TaskSampler
from viapoint.env.problem.validation import read_yaml, validate_mapping
from viapoint.env.robot.model import scipy_rotation
from viapoint.experiments.seeding import stable_seed

__all__ = ["SUITES", "Instance", "SuiteConfig", "SuiteError", "instances", "load_suite", "stable_seed"]

SUITES = Path(__file__).resolve().parent / "suite"
Spread = Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)]
AngleSpread = Annotated[float, Field(ge=0, le=np.pi, allow_inf_nan=False)]


class SuiteError(ValueError):
    """A suite file that cannot be used; the message names the field."""


class Family(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    name: str = Field(min_length=1, pattern=r"^[a-z0-9-]+$")
    scenarios: list[str] = Field(default_factory=list)
    #: A MotionBenchMaker problem file (relative to the suites' folder): the family is its first
    #: ``seeds`` valid draws (``mbm``), in place of ``scenarios``.
    mbm: str | None = None
    variants: list[str] = Field(min_length=1)
    obstacle_spread: Spread = 0.0
    goal_spread: Spread = 0.0
    obstacle_rotation_spread: AngleSpread = 0.0
    goal_orientation_spread: AngleSpread = 0.0
    seeds: int = Field(1, ge=1, le=1000)

    def spreads(self) -> tuple[float, float, float, float]:
        """``TaskSampler``'s spreads: obstacles, goal, obstacle rotations, goal orientation."""
        return self.obstacle_spread, self.goal_spread, self.obstacle_rotation_spread, self.goal_orientation_spread

    @model_validator(mode="after")
    def _known(self) -> Family:
        if self.mbm is not None:
            return self._known_mbm()
        if not self.scenarios:
            raise ValueError(f"{self.name}: name scenarios, or an mbm problem file")
        for scenario in self.scenarios:
            own = load_scenario(scenario).variants
            missing = [v for v in self.variants if v not in own]
            if missing:
                raise ValueError(f"{self.name}: {missing[0]!r} is not a variant of {scenario!r}")
        if self.seeds > 1 and not any(self.spreads()):
            raise ValueError(f"{self.name}: several seeds need a spread (obstacle_spread, goal_spread, "
                             "obstacle_rotation_spread or goal_orientation_spread)")
        return self


    def _known_mbm(self) -> Family:
        from viapoint.experiments.mbm import VARIANTS

        if self.scenarios or any(self.spreads()):
            raise ValueError(f"{self.name}: an mbm family draws its scenes as MBM does: no scenarios or spreads")
        if not self.mbm_path.is_file():
            raise ValueError(f"{self.name}: mbm: no such problem file {self.mbm!r} under {SUITES}")
        unknown = [v for v in self.variants if v not in VARIANTS]
        if unknown:
            raise ValueError(f"{self.name}: {unknown[0]!r} is not an imported variant ({sorted(VARIANTS)})")
        return self

    @property
    def mbm_path(self) -> Path:
        return SUITES / self.mbm if self.mbm is not None else SUITES


class SuiteConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    name: str = Field(min_length=1)
    description: str = ""
    families: list[Family] = Field(min_length=1)
    quick: list[str] = Field(default_factory=list, description="instance names of the --quick subset")

    @model_validator(mode="after")
    def _unique(self) -> SuiteConfig:
        names = [f.name for f in self.families]
        if len(set(names)) != len(names):
            raise ValueError("families: names must be unique")
        return self


@dataclass(frozen=True)
class Instance:
    """One problem of a suite: ``name`` is ``family/scenario/variant/seed``."""

    name: str
    family: str
    variant: str
    seed: int
    scenario: dict

    def problem(self) -> Problem:
        return Problem(parse_scenario(self.scenario, self.name), variant=self.variant)


def load_suite(name_or_path: str | Path) -> SuiteConfig:
    path = Path(name_or_path)
    if not path.is_file():
        path = SUITES / f"{name_or_path}.yaml"
    if not path.is_file():
        raise SuiteError(f"{name_or_path}: no such suite (shipped: {sorted(p.stem for p in SUITES.glob('*.yaml'))})")
    suite = validate_mapping(SuiteConfig, read_yaml(path, SuiteError), path.name, SuiteError)
    unknown = sorted(set(suite.quick) - {i.name for i in instances(suite, plan=False)})
    if unknown:
        raise SuiteError(f"{path.name}: field 'quick': no instance {unknown[0]!r}")
    return suite


def instances(suite: SuiteConfig, *, quick: bool = False, plan: bool = True) -> list[Instance]:
    """Every instance of ``suite`` (or its quick subset), in a fixed order.  ``plan=False``
    only names them (no goal is drawn, nothing is built)."""
    out = []
    for family in suite.families:
        if family.mbm is not None:
            out += _mbm_instances(family, suite.quick if quick else None, plan)
            continue
        for scenario in family.scenarios:
            for variant in family.variants:
                for seed in range(family.seeds):
                    name = f"{family.name}/{scenario}/{variant}/{seed}"
                    if quick and name not in suite.quick:
                        continue
                    data = _perturbed(scenario, variant, family, seed) if plan else {}
                    out.append(Instance(name, family.name, variant, seed, data))
    return out


def _mbm_instances(family: Family, quick: list[str] | None, plan: bool) -> list[Instance]:
    from viapoint.experiments.mbm import drawn_scenarios, load_problem

    stem = Path(family.mbm).stem
    names = [(f"{family.name}/{stem}/{variant}/{k}", variant, k) for variant in family.variants
             for k in range(family.seeds)]
    names = [n for n in names if quick is None or n[0] in quick]
    if not plan or not names:
        return [Instance(name, family.name, variant, k, {}) for name, variant, k in names]
    scenarios = drawn_scenarios(load_problem(family.mbm_path), family.seeds, family.name)
    return [Instance(name, family.name, variant, k, scenarios[k]) for name, variant, k in names]


def _perturbed(scenario: str, variant: str, family: Family, seed: int) -> dict:
    base = load_scenario(scenario)
    data = base.model_dump(mode="json", exclude_none=True)
    if not any(family.spreads()):
        return data
    with Problem(base, variant=variant) as problem:
        sampler = TaskSampler(problem, *family.spreads())
        task = sampler.draw(np.random.default_rng([seed, stable_seed(family.name), stable_seed(scenario)]))
    data["name"] = f"{scenario}~{family.name}-{seed}"
    data["goal"] = data["goal"] | {"position": [float(v) for v in task.goal]}  # a pose keeps its orientation
    if task.goal_rotation is not None:
        data["goal"]["orientation"] = _quaternion(task.goal_rotation)
    for obstacle, centre, rotation in zip(data["obstacles"], task.centres, task.rotations, strict=True):
        obstacle["position"] = [float(v) for v in centre]
        if obstacle.get("type") in ("box", "cylinder"):
            obstacle.pop("rpy", None)
            obstacle["orientation"] = _quaternion(rotation)
    return data


def _quaternion(rotation: np.ndarray) -> list[float]:
    return [float(v) for v in scipy_rotation().from_matrix(rotation).as_quat()]
