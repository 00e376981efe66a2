"""Benchmarks: a suite's instances x optimisers x seeds, run as sweep jobs and measured as
COCO and Dolan-More do.

A run reaches target ``f_best (1 + eps)`` of its instance at the first evaluation
(and second) where its best cost so far is at or below it, provided its result is
feasible: an infeasible plan reaches nothing, however cheap.  ``f_best`` is the
best-known reference (``references.py``) or the best feasible result of the runs at
hand, whichever is lower.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from viapoint.experiments.config import Job
from viapoint.experiments.suite import Instance, SuiteConfig, instances
from viapoint.optimizers import OptimizerChoice, SolveRequest, optimizer_spec

__all__ = [
    "EPSILONS",
    "MOTION",
    "BenchmarkJob",
    "Run",
    "benchmark_jobs",
    "motion_of",
    "performance_profile",
    "runs_of",
]

#: Target precisions: f_best (1 + eps).
EPSILONS = (1e-1, 1e-2, 1e-3, 1e-4)


@dataclass(frozen=True)
class BenchmarkJob:
    instance: Instance
    job: Job


def benchmark_jobs(suite: SuiteConfig, optimizers: list[str], budget: int, seeds: int,
                   quick: bool = False) -> list[BenchmarkJob]:
    """One job per instance x optimiser x seed (one seed for a deterministic optimiser)."""
    if not optimizers:
        raise ValueError("--optimizers: name at least one")
    specs = [optimizer_spec(name) for name in optimizers]  # ValueError names an unknown one
    out = []
    for instance in instances(suite, quick=quick):
        for name, spec in zip(optimizers, specs, strict=True):
            for seed in range(seeds if spec.stochastic else 1):
                request = SolveRequest(scenario=instance.scenario, variant=instance.variant, label=instance.name,
                                       optimizer=OptimizerChoice(name=name), seed=seed, budget=budget)
                out.append(BenchmarkJob(instance, Job(request)))
    return out


# -- runtimes ----------------------------------------------------------------------------

@dataclass(frozen=True)
class Run:
    """One benchmark run's measurements (``None``: not reached)."""

    instance: str
    family: str
    optimizer: str
    seed: int
    feasible: bool
    objective: float
    f_best: float
    evaluations: int
    seconds: float
    to_feasible: tuple[int, float] | None
    to_target: dict[float, tuple[int, float] | None]
    motion: dict = field(default_factory=dict)  # ``motion_of``: what the plan's motion measures

    @property
    def excess(self) -> float:
        """(f - f_best) / f_best, inf when infeasible."""
        if not self.feasible or not np.isfinite(self.f_best):
            return np.inf
        return (self.objective - self.f_best) / abs(self.f_best)


def runs_of(results: list[dict], families: dict[str, str], best: dict[str, float]) -> list[Run]:
    """The ``Run`` of every result (``families``: instance -> family)."""
    out = []
    for result in results:
        name = result["variant"]
        f_best = best.get(name, np.inf)
        history = result["history"]
        seconds = result.get("history_seconds") or [result["wall_time_s"]] * len(history)
        to_target = {}
        for eps in EPSILONS:
            target = f_best * (1 + eps)
            hit = next((i for i, (_, cost) in enumerate(history) if cost <= target), None)
            to_target[eps] = None if hit is None or not result["feasible"] else (int(history[hit][0]), seconds[hit])
        out.append(Run(name, families.get(name, name.split("/")[0]), result["optimizer"]["name"], result["seed"],
                       bool(result["feasible"]), float(result["objective"]), f_best, int(result["evaluations"]),
                       float(result["wall_time_s"]), _to_feasible(result), to_target, motion_of(result)))
    return out


#: The motion measures a benchmark compares beside the cost (``motion_of``), as the report names them.
MOTION = {"duration_s": "duration (s)", "duration_over_time_optimal": "T / T_toppra", "energy_J": "energy (J)",
          "power_sq_integral": "f3", "clearance_m": "clearance (mm)", "path_length_rad": "joint path (rad)"}


def motion_of(result: dict) -> dict:
    """A result's ``MOTION`` measures: its metrics, and the joint-space path length, the sum of
    |q_{k+1} - q_k| over the cost grid's samples (a chord sum: at most the curve's length)."""
    metrics = result.get("metrics", {})
    out = {key: metrics.get(key) for key in MOTION if key in metrics}
    q = (result.get("samples") or {}).get("q")
    if q:
        out["path_length_rad"] = float(np.linalg.norm(np.diff(np.asarray(q, dtype=float), axis=0), axis=1).sum())
    return {key: float(value) for key, value in out.items() if value is not None and np.isfinite(value)}


def _to_feasible(result: dict) -> tuple[int, float] | None:
    """When the run's best point was first feasible; a feasible result that the env's verdict
    (capsules, conservative) never passed counts at its end; an infeasible result never."""
    if not result["feasible"]:
        return None
    first = result.get("first_feasible")
    if first is None:
        return int(result["evaluations"]), float(result["wall_time_s"])
    return int(first["evaluations"]), float(first["seconds"])


def performance_profile(runs: list[Run], measure, taus: np.ndarray) -> dict[str, np.ndarray]:
    """Dolan-More: per optimiser, the share of instances whose measure is within tau of the best
    optimiser's.  ``measure(run)`` is a positive cost, inf for a failure; an optimiser's
    measure on an instance is the median over its seeds."""
    optimizers = sorted({r.optimizer for r in runs})
    names = sorted({r.instance for r in runs})
    table = np.full((len(optimizers), len(names)), np.inf)
    for i, optimizer in enumerate(optimizers):
        for j, name in enumerate(names):
            values = [measure(r) for r in runs if r.optimizer == optimizer and r.instance == name]
            if values:
                table[i, j] = float(np.median(values))
    best = table.min(axis=0)
    solvable = np.isfinite(best)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratios = np.where(solvable, table / np.where(best > 0, best, 1.0), np.inf)
    return {optimizer: np.array([(ratios[i] <= tau).mean() for tau in taus]) for i, optimizer in enumerate(optimizers)}
