"""Optimisers behind one interface: CMA-ES with BFGS polish (the default), BFGS, L-BFGS-B,
CMA-ES, Nelder-Mead, random search, and Nevergrad's by name (``ng:NAME``)."""

from viapoint.optimizers.objective import Objective, Progress, Stop
from viapoint.optimizers.pool import lower_priority, spawned_pool
from viapoint.optimizers.registry import (
    DEFAULT_BUDGET,
    DEFAULT_OPTIMIZER,
    OPTIMIZERS,
    OptimizeResult,
    minimize,
    optimizer_spec,
    validate_options,
)
from viapoint.optimizers.request import OptimizerChoice, SolveRequest
from viapoint.optimizers.scoring import safe_costs
from viapoint.optimizers.solve import ProblemCache, machine_info, result_document, software_versions, solve

__all__ = [
    "DEFAULT_BUDGET",
    "DEFAULT_OPTIMIZER",
    "OPTIMIZERS",
    "Objective",
    "OptimizeResult",
    "OptimizerChoice",
    "ProblemCache",
    "Progress",
    "SolveRequest",
    "Stop",
    "lower_priority",
    "machine_info",
    "minimize",
    "optimizer_spec",
    "result_document",
    "safe_costs",
    "software_versions",
    "solve",
    "spawned_pool",
    "validate_options",
]
