"""Optimisers behind one interface: BFGS, L-BFGS-B, CMA-ES, Nelder-Mead, random search, and
Nevergrad's by name (``ng:NAME``)."""

from viapoint.optimizers.objective import Objective, Progress, Stop, safe_costs
from viapoint.optimizers.registry import (
    DEFAULT_BUDGET,
    OPTIMIZERS,
    OptimizeResult,
    minimize,
    optimizer_spec,
    validate_options,
)

__all__ = [
    "DEFAULT_BUDGET",
    "OPTIMIZERS",
    "Objective",
    "OptimizeResult",
    "Progress",
    "Stop",
    "minimize",
    "optimizer_spec",
    "safe_costs",
    "validate_options",
]
