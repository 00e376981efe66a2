"""External optimisers by name: ``ng:NAME`` is Nevergrad's optimiser NAME.

It searches the gymnasium env's action space, the box [-1, 1]^D of the normalised
design (the env's action *is* that point), from the initial trajectory, and its
candidates are scored by the batched evaluation that the vector env's ``step``
uses (``Objective.batch``: reward = -cost), a population of ``batch`` candidates
per call; so its evaluations, history and verdict are counted exactly as every
built-in method's.  Nevergrad is the ``nevergrad`` extra (part of the dev set).
"""

from __future__ import annotations

import warnings

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from viapoint.optimizers.objective import Objective

__all__ = ["PREFIX", "NevergradOptions", "check_name", "nevergrad_names", "run_nevergrad"]

PREFIX = "ng:"


class NevergradOptions(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)  # as methods._Options
    batch: int = Field(16, ge=1, le=1024, description="candidates asked per batched evaluation (num_workers)")
    sigma: float = Field(0.2, gt=0, le=2, description="initial mutation scale in box units")


def nevergrad_names() -> list[str]:
    """Nevergrad's optimiser names; ValueError when the extra is not installed."""
    try:
        import nevergrad as ng
    except ImportError:
        raise ValueError("optimizer: ng:* needs Nevergrad: pip install 'viapoint[nevergrad]'") from None
    return sorted(ng.optimizers.registry)


def check_name(name: str) -> str:
    """``name`` if it is ``ng:`` and one of Nevergrad's optimisers; ValueError otherwise."""
    wanted = name[len(PREFIX):]
    names = nevergrad_names()
    if wanted not in names:
        close = [n for n in names if n.lower().startswith(wanted.lower()[:3])][:8]
        raise ValueError(f"optimizer: Nevergrad has no optimiser {wanted!r}"
                         + (f" (similar: {', '.join(close)})" if close else ""))
    return name


def run_nevergrad(name: str, objective: Objective, z0: np.ndarray, options: NevergradOptions, seed: int) -> str:
    """Ask ``batch`` candidates, score them in one batch, tell each, until the budget ends it."""
    import nevergrad as ng

    # Nevergrad warns when the start is near a bound; the start is the initial trajectory
    warnings.filterwarnings("ignore", category=ng.errors.NevergradRuntimeWarning)
    parametrization = ng.p.Array(init=np.clip(z0, -1.0, 1.0)).set_bounds(-1.0, 1.0).set_mutation(
        sigma=options.sigma)
    parametrization.random_state.seed(seed)
    optimizer = ng.optimizers.registry[name[len(PREFIX):]](
        parametrization=parametrization, budget=max(objective.budget - objective.evaluations, 1),
        num_workers=options.batch)
    while True:
        asked = [optimizer.ask() for _ in range(options.batch)]
        for candidate, cost in zip(asked, objective.batch([c.value for c in asked]), strict=False):
            optimizer.tell(candidate, cost)
        objective.iteration_done()
