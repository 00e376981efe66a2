"""What an optimisation run returns."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["OptimizeResult"]


@dataclass(frozen=True)
class OptimizeResult:
    """The best design found and how the run went.

    Attributes:
        x: Best design vector, physical units.
        z: The same point of the normalised box.
        objective: Its cost on the cost grid (N samples).
        evaluations: Objective evaluations spent.
        iterations: Optimiser iterations (generations for CMA-ES).
        wall_time_s: Wall-clock time of the run.
        history: ``[evaluations, best objective]`` at every improvement.
        history_seconds: Seconds since the start of each ``history`` entry.
        first_feasible: ``(evaluations, seconds)`` where the best point so far first
            passed the dense-grid verdict, or None.
        status: ``"converged"``, ``"budget"`` or ``"cancelled"``.
        message: The method's own word on how it ended.
        failures: Candidates scored infeasible because their evaluation failed.
    """

    x: np.ndarray
    z: np.ndarray
    objective: float
    evaluations: int
    iterations: int
    wall_time_s: float
    history: list[list[float]]
    history_seconds: list[float]
    first_feasible: tuple[int, float] | None
    status: str
    message: str
    failures: int
