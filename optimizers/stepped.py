"""scipy's SLSQP driven one request at a time, so that several can run side by side.

``scipy.optimize.minimize(method="SLSQP")`` loops over its compiled routine (scipy >= 1.16:
``_slsqplib.slsqp``, reverse communication), calling the objective wherever the routine asks.
``SteppedSLSQP`` is that loop turned inside out: it says what it wants (the value and
constraints, or their gradients, at a point) and is told the answer, then runs the routine to
its next request.  It walks the same iterates to the bit (tested), and a caller that holds
several can score their requests in one batch, or stop any of them between two requests.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize._slsqplib import slsqp as _routine

__all__ = ["EXIT_MODES", "SteppedSLSQP"]

#: scipy's messages for the routine's exit modes.
EXIT_MODES = {
    -1: "Gradient evaluation required (g & a)",
    0: "Optimization terminated successfully",
    1: "Function evaluation required (f & c)",
    2: "More equality constraints than independent variables",
    3: "More than 3*n iterations in LSQ subproblem",
    4: "Inequality constraints incompatible",
    5: "Singular matrix E in LSQ subproblem",
    6: "Singular matrix C in LSQ subproblem",
    7: "Rank-deficient equality constraint subproblem HFTI",
    8: "Positive directional derivative for linesearch",
    9: "Iteration limit reached",
}


class SteppedSLSQP:
    """SLSQP in the box [lower, upper]^n with ``constraints`` inequality constraints (>= 0).

    ``wants`` is ``"value"`` (the objective and the constraints at ``point``: ``tell_value``),
    ``"gradient"`` (their gradient and Jacobian there: ``tell_gradient``) or None once it has
    ended, with scipy's ``message``.  ``iterations`` counts the major iterations; ``iterated``
    says whether one was completed since the caller last cleared it (an answer to a value and
    one to a gradient can both come in one step of several routines).

    Args:
        x0: The start (clipped into the box, as scipy does).
        constraints: How many inequality constraints the answers hold.
        ftol: scipy's ``ftol``.
        maxiter: scipy's ``maxiter``.
    """

    def __init__(self, x0: np.ndarray, constraints: int, ftol: float, maxiter: int = 10**6,
                 lower: float = -1.0, upper: float = 1.0) -> None:
        n, m = len(x0), constraints
        self._lower, self._upper = np.full(n, float(lower)), np.full(n, float(upper))
        self._x = np.clip(np.asarray(x0, dtype=float).ravel(), lower, upper)
        self._state = {"acc": ftol, "alpha": 0.0, "f0": 0.0, "gs": 0.0, "h1": 0.0, "h2": 0.0, "h3": 0.0,
                       "h4": 0.0, "t": 0.0, "t0": 0.0, "tol": 10.0 * ftol, "exact": 0, "inconsistent": 0,
                       "reset": 0, "iter": 0, "itermax": int(maxiter), "line": 0, "m": m, "meq": 0, "mode": 0,
                       "n": n}
        # scipy's workspace sizes (no equality constraints)
        self._indices = np.zeros(max(m + 2 * n + 2, 1), dtype=np.int32)
        size = n * (n + 1) // 2 + 3 * m * n + 9 * m + 8 * n * n + 35 * n + 28 + (2 * n * (n + 1) if m == 0 else 0)
        self._buffer = np.zeros(max(size, 1))
        self._multipliers = np.zeros(max(1, m + 2 * n + 2))
        self._normals = np.zeros((max(1, m), n), order="F")
        self._margins = np.zeros(max(1, m))
        self._value, self._gradient = 0.0, np.zeros(n)
        self._started = False
        self.wants: str | None = "value"
        self.iterations, self.iterated = 0, False
        self.message = ""

    @property
    def point(self) -> np.ndarray:
        """Where the answer is wanted (a copy, inside the box: the routine may step past it by an
        ulp, scipy clips too)."""
        return np.clip(self._x, self._lower, self._upper)

    @property
    def x(self) -> np.ndarray:
        """The routine's current iterate (its solution once it has ended)."""
        return self._x.copy()

    def tell_value(self, value: float, margins: np.ndarray) -> None:
        """The objective and the constraints at ``point``."""
        assert self.wants == "value", f"the routine wants {self.wants}"
        self._value = float(value)
        self._margins[: len(margins)] = margins
        if not self._started:
            self.wants = "gradient"
            return
        self._advance()

    def tell_gradient(self, gradient: np.ndarray, jacobian: np.ndarray) -> None:
        """The objective's gradient and the constraints' Jacobian (m, n) at ``point``."""
        assert self.wants == "gradient", f"the routine wants {self.wants}"
        self._gradient = np.asarray(gradient, dtype=float)
        if len(jacobian):
            self._normals[: len(jacobian)] = jacobian
        self._started = True
        self._advance()

    def _advance(self) -> None:
        before = self._state["iter"]
        _routine(self._state, self._value, self._gradient, self._normals, self._margins, self._x,
                 self._multipliers, self._lower, self._upper, self._buffer, self._indices)
        mode = self._state["mode"]
        self.iterations = self._state["iter"]
        self.iterated = self.iterated or self.iterations > before  # cleared by whoever reports it
        if abs(mode) == 1:
            self.wants = "value" if mode == 1 else "gradient"
        else:
            self.wants, self.message = None, EXIT_MODES.get(mode, f"exit mode {mode}")
