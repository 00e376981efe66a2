"""What evaluating design vectors produces: one candidate's ``Evaluation``, a ``BatchEvaluation``."""

from __future__ import annotations

from collections.abc import Callable, Iterator, MutableMapping
from dataclasses import dataclass, fields

import numpy as np

from viapoint.env.core.evaluator import RawBatch
from viapoint.env.problem.spline import SampledMotion

__all__ = ["BatchEvaluation", "Evaluation", "LazyMetrics", "column_row"]


class LazyMetrics(MutableMapping):
    """A batch's metric arrays, formed by ``form`` when first read: an optimiser scores thousands
    of candidates and reads the metrics of a few (its best, its reports), so most batches never
    form theirs.  A copy (pickled, ``dict(...)``) is a plain dict."""

    def __init__(self, form: Callable[[], dict]) -> None:
        self._form: Callable[[], dict] | None = form
        self._values: dict = {}

    def _formed(self) -> dict:
        if self._form is not None:
            form, self._form = self._form, None
            self._values = {**form(), **self._values}
        return self._values

    def __getitem__(self, name: str):
        return self._formed()[name]

    def __setitem__(self, name: str, value) -> None:
        self._formed()[name] = value

    def __delitem__(self, name: str) -> None:
        del self._formed()[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._formed())

    def __len__(self) -> int:
        return len(self._formed())

    def __reduce__(self):
        return dict, (dict(self._formed()),)

    def __repr__(self) -> str:
        return f"LazyMetrics({self._formed()!r})"


@dataclass(frozen=True)
class Evaluation:
    """Everything one evaluation of a design vector produced."""

    objective: float
    criteria: dict[str, float]
    scaled: dict[str, float]
    penalty: float
    metrics: dict
    motion: SampledMotion
    torque: np.ndarray
    #: (F, K) per fine-grid sample and obstacle: exact at each obstacle's closest sample and its
    #: neighbours, a lower bound elsewhere, inf where skipped (``core.evaluate``); exact distances
    #: at any configurations: ``problem.evaluator.distances``.
    distances: np.ndarray


@dataclass(frozen=True)
class BatchEvaluation:
    """B evaluations at once: arrays with one row per candidate.

    Attributes:
        objective: (B,) cost; ``INFEASIBLE_COST`` where a candidate is not a valid design.
        criteria, scaled: Per criterion name, (B,).
        penalty: (B,) limit penalty.
        metrics: Per metric name, (B,) or (B, n) arrays (see ``Problem``; a ``LazyMetrics``).
        valid: (B,) whether each row was a valid design vector.
        raw: The kernel's output (cost-grid motion and torques, fine-grid distances).
        x: (B, D) the design vectors as evaluated (see ``Problem.design``).
    """

    objective: np.ndarray
    criteria: dict[str, np.ndarray]
    scaled: dict[str, np.ndarray]
    penalty: np.ndarray
    metrics: MutableMapping[str, np.ndarray]
    valid: np.ndarray
    raw: RawBatch
    x: np.ndarray

    def __len__(self) -> int:
        return int(self.objective.shape[0])

    def columns(self) -> dict:
        """The metrics of every candidate as columns: name -> (B,) array (float or bool), an
        object array of per-joint lists, or a nested dict of columns (criteria, scaled).

        ``item(i).metrics`` is row i of these; the vector environment's infos are these.
        """
        out: dict = {}
        for name, values in self.metrics.items():
            if values.ndim > 1:
                column = np.empty(len(self), dtype=object)
                column[:] = values.tolist()
                out[name] = column
            else:
                out[name] = values.astype(bool if values.dtype == bool else float)
        if not self.raw.distances.shape[-1]:  # no obstacles: no clearance
            for name in ("clearance_m", "mesh_clearance_m"):
                if name in out:
                    out[name] = np.full(len(self), None, dtype=object)
        unbounded = ~(self.metrics["f3_lower_bound"] > 0)
        if unbounded.any():  # no lift, no bound: the ratio has no value
            ratio = out["f3_over_bound"].astype(object)
            ratio[unbounded] = None
            out["f3_over_bound"] = ratio
        out.update(
            power_sq_integral=self.criteria["power"].astype(float),
            criteria={k: v.astype(float) for k, v in self.criteria.items()},
            scaled={k: v.astype(float) for k, v in self.scaled.items()},
            penalty=self.penalty.astype(float),
            objective=self.objective.astype(float),
        )
        return out

    def take(self, rows) -> BatchEvaluation:
        """The candidates ``rows`` (indices or a mask) as a batch of their own."""
        if len(self) == 1 and isinstance(rows, list) and rows == [0]:
            return self

        def pick(arrays: dict) -> dict:
            return {k: v[rows] for k, v in arrays.items()}

        raw = RawBatch(*(getattr(self.raw, f.name)[rows] for f in fields(RawBatch)))
        return BatchEvaluation(self.objective[rows], pick(self.criteria), pick(self.scaled), self.penalty[rows],
                               LazyMetrics(lambda: pick(self.metrics)), self.valid[rows], raw, self.x[rows])

    def item(self, i: int) -> Evaluation:
        """Candidate ``i`` as an ``Evaluation`` with plain Python metrics."""
        metrics = column_row(self.columns(), i)
        criteria, scaled = metrics["criteria"], metrics["scaled"]
        objective, penalty = metrics["objective"], metrics["penalty"]
        raw = self.raw
        motion = SampledMotion(raw.t[i], raw.q[i], raw.qd[i], raw.qdd[i])
        return Evaluation(objective, criteria, scaled, penalty, metrics, motion, raw.torque[i], raw.distances[i])


def column_row(columns: dict, i: int) -> dict:
    """Row i of ``BatchEvaluation.columns()`` as plain Python values."""
    out = {}
    for name, column in columns.items():
        if isinstance(column, dict):
            out[name] = column_row(column, i)
        else:
            value = column[i]
            out[name] = value.item() if isinstance(value, np.generic) else value
    return out
