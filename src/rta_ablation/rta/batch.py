"""Filters applied to many states at once: the vector form a filter may declare, and the
RTA wrapper's rules for a batch of rows.

A filter's vector form (`BatchableFilter.batch`) filters k states and desired actions as
arrays, each row bitwise what its `filter` gives for that row alone. A filter without one is
called row by row (`RowByRow`), which is exact by construction; a filter that is not
`memoryless` is only ever given the rows of one episode, in the order its scalar calls
would come.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from rta_ablation.envs.batch import BoolArray, rows_dot
from rta_ablation.envs.interface import FloatArray
from rta_ablation.rta.base import RTAFilter


class FilteredRows(NamedTuple):
    """The outcome of filtering k rows: what `RTAResult` says of each.

    Attributes:
        u_actual: (k × m) the actions to execute.
        intervened: (k,) the filter changed the action.
        infeasible: (k,) the filter's QP had no solution and its fallback ran.
    """

    u_actual: FloatArray
    intervened: BoolArray
    infeasible: BoolArray


class FilterBatch(Protocol):
    """A filter's vector form."""

    def filter_rows(self, states: FloatArray, u_desired: FloatArray) -> FilteredRows:
        """Filter each row's desired action (k × m) at its state (k × n); the desired
        actions are finite."""
        ...


@runtime_checkable
class BatchableFilter(Protocol):
    """A filter that declares a vector form (optional; see docs/interface.md)."""

    def batch(self) -> FilterBatch | None:
        """The vector form, or None where the filter's set-up has none."""
        ...


class RowByRow:
    """The vector form of any filter: its `filter` called on each row in turn."""

    def __init__(self, rta: RTAFilter) -> None:
        self.rta = rta

    def filter_rows(self, states: FloatArray, u_desired: FloatArray) -> FilteredRows:
        results = [self.rta.filter(s, u) for s, u in zip(states, u_desired, strict=True)]
        k = len(results)
        return FilteredRows(
            np.array([r.u_actual for r in results]).reshape(k, -1),
            np.array([r.intervened for r in results], dtype=bool),
            np.array([r.infeasible for r in results], dtype=bool),
        )


def filter_batch(rta: RTAFilter) -> FilterBatch:
    """The filter's own vector form if it declares one, else `RowByRow`."""
    own = rta.batch() if isinstance(rta, BatchableFilter) else None
    return own if own is not None else RowByRow(rta)


class WrappedRows(NamedTuple):
    """What `RTAWrapper.step` puts in `info["rta"]` (the parts a row counts), per row."""

    u_actual: FloatArray
    intervened: BoolArray
    infeasible: BoolArray
    correction: FloatArray


class BatchWrapper:
    """`RTAWrapper`'s rules for k rows: a desired action with NaN or inf goes to the backup
    (an intervention, correction NaN), every other through the filter's vector form, and the
    correction is ‖u_actual − u_desired‖₂ computed as the wrapper computes it."""

    def __init__(self, rta: RTAFilter) -> None:
        self.rta = rta
        self.rows = filter_batch(rta)

    def apply(self, states: FloatArray, actions: NDArray[np.floating]) -> WrappedRows:
        u_desired = np.asarray(actions, dtype=np.float64)
        invalid = ~np.isfinite(u_desired.sum(axis=1))
        # Every row is valid but for a diverging policy: then only the valid ones are
        # filtered (a slice keeps the common case free of copies).
        valid = np.flatnonzero(~invalid) if invalid.any() else slice(None)
        u_actual = np.empty_like(u_desired)
        intervened = invalid.copy()
        infeasible = np.zeros(u_desired.shape[0], dtype=bool)
        correction = np.full(u_desired.shape[0], np.nan)
        for i in np.flatnonzero(invalid):
            u_actual[i] = self.rta.backup(states[i])
        if not invalid.all():
            out = self.rows.filter_rows(states[valid], u_desired[valid])
            u_actual[valid] = out.u_actual
            intervened[valid] = out.intervened
            infeasible[valid] = out.infeasible
            correction[valid] = np.sqrt(rows_dot(out.u_actual - u_desired[valid]))
        return WrappedRows(u_actual, intervened, infeasible, correction)
