"""The optimisation methods. Each runs on an ``Objective`` over the box [-1, 1]^D.

A method returns a short message when it ends by itself; the budget and
cancellation end it through ``Stop`` (raised by the objective).
"""

from __future__ import annotations

from collections import deque
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field
from scipy.optimize import minimize

from viapoint.optimizers.objective import Objective
from viapoint.optimizers.pycma import cma

__all__ = [
    "RESTART_GAIN",
    "BFGSOptions",
    "BFGSStepOptions",
    "CMAESOptions",
    "LBFGSBOptions",
    "NelderMeadOptions",
    "QuasiNewtonOptions",
    "RandomSearchOptions",
    "cma_generations",
    "default_popsize",
    "quasi_newton",
    "run_bfgs",
    "run_cmaes",
    "run_lbfgsb",
    "run_nelder_mead",
    "run_random_search",
]


class _Options(BaseModel):
    # strict: an integer option takes an integer, not "8", 8.0 or true (a float option takes an integer too)
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)


class _WarmStart(_Options):
    """Options of methods that can start with a stage free of the obstacle term.

    A start that passes through obstacles makes a local search leave collision by
    the steepest way out, which often commits it to a poor route.  The study, too,
    plans in the unrestricted workspace first: the warm start minimises the cost
    without the obstacle term for a share of the budget, then the full cost from
    where that stage ended.
    """

    warm_start: bool = Field(True, description="first minimise without the obstacle term")
    warm_share: float = Field(0.4, gt=0, lt=1, description="budget share of the warm start")


class QuasiNewtonOptions(_WarmStart):
    """Quasi-Newton options.  The gradient is exact by default: reverse mode through the
    spline, the dynamics, the distances and the on-goal projection, counted as three
    evaluations (the point and about two more of arithmetic).  ``gradient="central"``
    differences the cost instead, all 2 D + 1 points in one batched evaluation (the
    way before the adjoint existed; kept to compare).

    Central differences are exact for the quadratic position and limit terms
    (a forward difference adds ``c J^2 eps`` there, which with the position
    term's (1 mm)^-2 scale swamps the true gradient).  Their step ``eps`` (in box
    units, also the step of the curvature estimate that scales each BFGS start)
    suits this cost: distances and dynamics are exact double-precision values with
    no contact solver noise, so truncation, not rounding, limits it.
    """

    gradient: Literal["adjoint", "central"] = Field("adjoint", description="exact reverse-mode gradient, or "
                                                    "central differences of the cost")
    eps: float = Field(1e-6, gt=0, le=0.1, description="central-difference step in box units")
    gtol: float = Field(1e-5, gt=0, description="gradient-norm stopping tolerance")
    restarts: int = Field(20, ge=0, le=1000, description="fresh starts from the best point while it improves")
    stall_tolerance: float | None = Field(None, gt=0, lt=1, description="end when the best cost fell by less "
                                          "than this share of itself over the last stall_window gradient "
                                          "evaluations (default: no stall test)")
    stall_window: int = Field(30, ge=1, le=100_000, description="gradient evaluations of the stall test, "
                              "line-search points included")


class BFGSStepOptions(QuasiNewtonOptions):
    """BFGS adds the length of its first step (L-BFGS-B's line search sets its own)."""

    initial_step: float = Field(0.05, gt=0, le=2, description="length of the first step in box units")


class _GlobalMove(_Options):
    """A local method that ends with an infeasible plan and budget left makes a global move
    (``hybrid.with_global_move``): cmaes-bfgs from where it ended, on the budget left."""

    global_move: bool = Field(True, description="when the plan ends infeasible with budget left, search "
                              "globally from it (cmaes-bfgs on the budget left)")


class LBFGSBOptions(_GlobalMove, QuasiNewtonOptions):
    pass


class BFGSOptions(_GlobalMove, BFGSStepOptions):
    pass


class NelderMeadOptions(_WarmStart):
    initial_step: float = Field(0.1, gt=0, le=1, description="simplex edge in box units")
    xatol: float = Field(1e-6, gt=0)
    fatol: float = Field(1e-8, gt=0)


class CMAESOptions(_WarmStart):
    popsize: int | None = Field(None, ge=2, le=512, description="default 2 (4 + 3 ln D), twice pycma's")
    sigma0: float = Field(0.2, gt=0, le=2, description="initial step size in box units")
    restarts: int = Field(0, ge=0, le=9, description="IPOP restarts, doubling popsize each")
    workers: int | None = Field(None, ge=1, le=64, description="processes evaluating each population "
                                "(default: chosen from the measured cost of a population)")
    tolfun: float = Field(1e-9, gt=0)
    warm_sigma: float = Field(0.25, gt=0, le=1, description="sigma0 factor after the warm start")


class RandomSearchOptions(_Options):
    batch: int = Field(32, ge=1, le=4096, description="candidates drawn per iteration")
    workers: int | None = Field(None, ge=1, le=64, description="processes (default: chosen from the measured cost)")


#: A quasi-Newton restart is worth another only if it lowered the cost by this share.
RESTART_GAIN = 1e-3
#: BFGS starts a variable this far inside a face of the box (where sin has no slope).
FACE_MARGIN = 1e-3


def _scipy_callback(objective: Objective):
    def callback(*_args, **_kwargs) -> None:
        objective.iteration_done()

    return callback


class _Stalled(Exception):
    """Raised from a quasi-Newton run's cost function: the stall test ended the run."""


class _StallWatch:
    """The stall test: ends a quasi-Newton run once its best cost has fallen by less than
    ``tolerance`` (a share of it) over its last ``window`` gradient evaluations.

    Near a run's end, line searches on a cost that is only piecewise smooth creep by parts in
    1e-7 ("precision loss") for a fifth or more of the evaluations, and each restart from there
    spends a derivative estimate and more such line searches; a front's points need the cost
    to a few 1e-5, not to the last digit.  Counted in gradient evaluations, not iterations,
    since a failing line search is many evaluations in one iteration.
    """

    def __init__(self, objective: Objective, tolerance: float | None, window: int) -> None:
        self.objective, self.tolerance = objective, tolerance
        self.bests: deque[float] = deque(maxlen=window + 1)  # the window's first best and those after

    def check(self) -> None:
        if self.tolerance is None:
            return
        self.bests.append(best := self.objective.best_objective)
        if len(self.bests) == self.bests.maxlen:
            before = self.bests[0]
            if before - best < self.tolerance * max(abs(before), 1e-12):
                raise _Stalled


def quasi_newton(objective: Objective, z0: np.ndarray, options: QuasiNewtonOptions, bounded: bool) -> str:
    """BFGS or L-BFGS-B on the exact (or central-difference) gradient, restarted from the
    best point while that improves.

    The cost is only piecewise smooth (the sample and link closest to an obstacle
    change as the motion changes), so a line search can stall at a kink with a
    stale Hessian; a fresh start there usually moves on.  Each BFGS start scales
    the initial inverse Hessian so that the first step is ``initial_step`` long in
    the box, rather than scipy's unit-length steepest-descent step, which leaps
    across the box whenever the start is in collision (the penetration term is steep).
    """

    watch = _StallWatch(objective, options.stall_tolerance, options.stall_window)

    def fun(z: np.ndarray) -> tuple[float, np.ndarray]:
        watch.check()
        if options.gradient == "central":
            return objective.central_value_and_gradient(z, options.eps)
        return objective.value_and_gradient(z)

    def fun_angles(u: np.ndarray) -> tuple[float, np.ndarray]:
        value, gradient = fun(np.sin(u))
        return value, gradient * np.cos(u)

    message, start = "", z0
    try:
        for _ in range(options.restarts + 1):
            before = objective.best_objective
            settings = {"gtol": options.gtol, "maxiter": 10**6}
            if bounded:
                result = minimize(fun, start, jac=True, method="L-BFGS-B", bounds=[(-1.0, 1.0)] * len(start),
                                  options={**settings, "maxfun": 10**9}, callback=_scipy_callback(objective))
            else:
                # BFGS knows no bounds: it runs on angles u with z = sin(u), so every step
                # stays in the box and a variable can rest on a face with zero slope there.
                u = np.arcsin(np.clip(start, -1.0 + FACE_MARGIN, 1.0 - FACE_MARGIN))
                _, gradient, curvature = objective.derivatives(np.sin(u), options.eps)
                slope = gradient * np.cos(u)
                bend = curvature * np.cos(u) ** 2 - gradient * np.sin(u)
                result = minimize(fun_angles, u, jac=True, method="BFGS", callback=_scipy_callback(objective),
                                  options={**settings, "hess_inv0": _initial_inverse_hessian(slope, bend,
                                                                                            options.initial_step)})
            message, start = str(result.message), objective.best_z
            # a start that met the gradient test is at a stationary point: another would only confirm it
            # (L-BFGS-B also stops "successfully" on a small relative reduction of f, which is no such test)
            stationary = result.success and (not bounded or "PROJECTED GRADIENT" in message.upper())
            if stationary or objective.best_objective >= before - RESTART_GAIN * max(1.0, abs(before)):
                break
    except _Stalled:
        return (f"stalled: the best cost fell by less than {options.stall_tolerance:g} of itself over "
                f"{options.stall_window} gradient evaluations")
    return message


def _initial_inverse_hessian(gradient: np.ndarray, curvature: np.ndarray, step: float) -> np.ndarray:
    """A diagonal first guess of the inverse Hessian: the measured curvature of each
    variable where it is positive, bounded so that the first step is at most ``step`` long.

    The position term is scaled by (1 mm)^-2, so the final configuration's
    variables are curved 1e6 times more than the others; a scalar first guess
    makes BFGS spend its early iterations learning just that.
    """
    cap = step / max(float(np.linalg.norm(gradient)), 1e-12)
    with np.errstate(divide="ignore"):
        inverse = np.where(curvature > 0, 1.0 / curvature, cap)
    return np.diag(np.minimum(inverse, cap))


def run_bfgs(objective: Objective, z0: np.ndarray, options: BFGSOptions, seed: int) -> str:
    return quasi_newton(objective, z0, options, bounded=False)


def run_lbfgsb(objective: Objective, z0: np.ndarray, options: LBFGSBOptions, seed: int) -> str:
    return quasi_newton(objective, z0, options, bounded=True)


def run_nelder_mead(objective: Objective, z0: np.ndarray, options: NelderMeadOptions, seed: int) -> str:
    simplex = np.vstack([z0, z0 + options.initial_step * np.eye(len(z0))])
    simplex[1:] = np.where(simplex[1:] > 1.0, simplex[1:] - 2 * options.initial_step, simplex[1:])
    result = minimize(
        objective,
        z0,
        method="Nelder-Mead",
        options={
            "initial_simplex": simplex,
            "xatol": options.xatol,
            "fatol": options.fatol,
            "maxiter": 10**9,
            "maxfev": 10**9,
        },
        callback=_scipy_callback(objective),
    )
    return str(result.message)


def default_popsize(dimension: int) -> int:
    """CMA-ES population: twice pycma's 4 + 3 ln D."""
    return 2 * (4 + int(3 * np.log(dimension)))


def cma_generations(objective: Objective, strategy: cma.CMAEvolutionStrategy, until: float = np.inf) -> None:
    """pycma's ask and tell on angles u (z = sin u), each population one batched evaluation,
    until the strategy stops or the next population would pass ``until`` evaluations."""
    while not strategy.stop() and objective.evaluations + strategy.popsize <= until:
        candidates = strategy.ask()
        strategy.tell(candidates, objective.batch(np.sin(candidates)))
        objective.iteration_done()


def run_cmaes(objective: Objective, z0: np.ndarray, options: CMAESOptions, seed: int) -> str:
    """pycma ask/tell, each population one batched evaluation; IPOP restarts resume from the best point.

    The search runs on angles u with z = sin(u), unbounded: the sine folds every
    sample back into the box smoothly (a reflection without a kink), and pycma's
    own bound handling, which costs more than an evaluation here, is not needed.
    """
    # Twice pycma's default population: a batch of 20 costs little more than one of
    # 10, and the larger population is the more robust on this cost (measured).
    base = options.popsize or default_popsize(len(z0))
    # After a warm start the search is already near a good route: search closer.
    sigma0 = options.sigma0 * (options.warm_sigma if objective.evaluations > 1 else 1.0)
    stops = {}
    for restart in range(options.restarts + 1):
        start = z0 if restart == 0 else objective.best_z
        strategy = cma.CMAEvolutionStrategy(
            np.arcsin(np.clip(start, -1.0, 1.0)),
            sigma0,
            {
                "popsize": base * 2**restart,
                # pycma takes seed 0 as "from the clock": shift so every seed is fixed.
                "seed": seed + 1 + 1000 * restart,
                "tolfun": options.tolfun,
                "verbose": -9,
            },
        )
        cma_generations(objective, strategy)
        stops = dict(strategy.stop())
    return "cma: " + ", ".join(f"{k}={v}" for k, v in stops.items())


def run_random_search(objective: Objective, z0: np.ndarray, options: RandomSearchOptions, seed: int) -> str:
    """Uniform samples of the box: the baseline every method should beat."""
    rng = np.random.default_rng(seed)
    while True:
        objective.batch(rng.uniform(-1.0, 1.0, size=(options.batch, len(z0))))
        objective.iteration_done()
