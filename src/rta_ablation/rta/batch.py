"""Filters applied to many states at once: the vector form a filter may declare, and the
RTA wrapper's rules for a batch of rows.

A filter's vector form (`BatchableFilter.batch`) filters k states and desired actions as
arrays, each row bitwise what its `filter` gives for that row alone. A filter without one is
called row by row (`RowByRow`), which is exact by construction. A filter that is not
`memoryless` is only ever given the rows of one episode, in the order its scalar calls
would come, unless it guards its memory (`StateGuarded`): then the rows of several
episodes come together, and `OrderedRows` keeps the calls that use the memory in the
sequential evaluation's order.
"""

from __future__ import annotations

from collections.abc import Sequence
from contextlib import AbstractContextManager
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


class WouldChangeState(Exception):
    """Raised by a filter's `filter` inside its `state_held()` when the call would change
    the filter's state, before anything has changed."""


@runtime_checkable
class StateGuarded(Protocol):
    """A filter with memory that can say when a call would use it (optional; see
    docs/interface.md): its episodes may then step side by side, in the order they need
    its memory."""

    def state_held(self) -> AbstractContextManager[None]:
        """Within it, a `filter` call that would change the filter's state (read from it
        or write to it) raises `WouldChangeState` instead, having changed nothing."""
        ...


def state_guarded(rta: RTAFilter) -> bool:
    """Whether the filter offers `StateGuarded.state_held`."""
    return callable(getattr(rta, "state_held", None))


class OrderedRows:
    """Rows of a filter with memory filtered in the order a sequential evaluation gives
    them to it: rows marked `free` (at most one episode's) may use the filter's memory;
    any other row is filtered with the memory held, and a row that would use it is left
    for later (`held`). Its episode then waits, and steps once every earlier episode of the
    filter has ended, so the filter sees its calls that use memory in the sequential order
    and every row is bitwise the sequential one."""

    def __init__(self, rta: RTAFilter) -> None:
        self.rta = rta
        guarded: StateGuarded = rta  # type: ignore[assignment]
        self._held = guarded.state_held

    def filter_ordered(
        self, states: FloatArray, u_desired: FloatArray, free: BoolArray
    ) -> tuple[FilteredRows, BoolArray]:
        """The rows' outcomes (those of held rows undefined) and which rows are held."""
        k = states.shape[0]
        u_actual = u_desired.copy()  # what held rows keep: finite, never used
        intervened = np.zeros(k, dtype=bool)
        infeasible = np.zeros(k, dtype=bool)
        held = np.zeros(k, dtype=bool)
        for i in range(k):
            if free[i]:
                result = self.rta.filter(states[i], u_desired[i])
            else:
                try:
                    with self._held():
                        result = self.rta.filter(states[i], u_desired[i])
                except WouldChangeState:
                    held[i] = True
                    continue
            u_actual[i], intervened[i], infeasible[i] = (
                result.u_actual,
                result.intervened,
                result.infeasible,
            )
        return FilteredRows(u_actual, intervened, infeasible), held


Presolved = tuple[FloatArray, BoolArray, BoolArray]
"""What `Presolving.presolve` gives k rows: their actions and whether the filter intervened
(both defined where decided), and which rows it decided."""


@runtime_checkable
class Presolving(Protocol):
    """An ordered vector form (an `OrderedRows`, which filters the rows it leaves) that
    decides some rows without the filter's memory, as a function of the rows and of the
    settings the filter was built from only: two filters built alike then decide those rows
    alike, and one call serves both (`apply_together`)."""

    def presolves(self) -> bool:
        """Whether `presolve` decides any row at present."""
        ...

    def presolve(self, states: FloatArray, u_desired: FloatArray) -> Presolved:
        """The rows decided without the filter's memory, each row the same in any batch."""
        ...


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
        own = self.rows if isinstance(self.rows, OrderedRows) else None
        self.ordered = (own or OrderedRows(rta)) if state_guarded(rta) else None
        """The rows filtered in the sequential order (`OrderedRows`), for a filter with
        memory that guards it; None otherwise."""
        self._presolving = self.ordered if isinstance(self.ordered, Presolving) else None
        """The ordered vector form when it presolves (`Presolving`); None otherwise."""

    def presolving(self) -> Presolving | None:
        """The ordered vector form when it presolves rows at present (`Presolving`)."""
        rows = self._presolving
        return rows if rows is not None and rows.presolves() else None

    def apply(
        self, states: FloatArray, actions: NDArray[np.floating], free: BoolArray | None = None
    ) -> tuple[WrappedRows, BoolArray | None]:
        """The rows' outcomes, and with `free` (rows that may use the filter's memory; see
        `OrderedRows`) which rows are held: their outcomes are undefined."""
        u_desired = np.asarray(actions, dtype=np.float64)
        invalid = ~np.isfinite(u_desired.sum(axis=1))
        # Every row is valid but for a diverging policy: then only the valid ones are
        # filtered (a slice keeps the common case free of copies).
        valid = np.flatnonzero(~invalid) if invalid.any() else slice(None)
        u_actual = np.empty_like(u_desired)
        intervened = invalid.copy()
        infeasible = np.zeros(u_desired.shape[0], dtype=bool)
        correction = np.full(u_desired.shape[0], np.nan)
        held = None if free is None else np.zeros(u_desired.shape[0], dtype=bool)
        for i in np.flatnonzero(invalid):
            u_actual[i] = self.rta.backup(states[i])
        if not invalid.all():
            if free is None:
                out = self.rows.filter_rows(states[valid], u_desired[valid])
            else:
                assert self.ordered is not None and held is not None
                out, held[valid] = self.ordered.filter_ordered(
                    states[valid], u_desired[valid], free[valid]
                )
            u_actual[valid] = out.u_actual
            intervened[valid] = out.intervened
            infeasible[valid] = out.infeasible
            correction[valid] = np.sqrt(rows_dot(out.u_actual - u_desired[valid]))
        return WrappedRows(u_actual, intervened, infeasible, correction), held


def apply_together(
    pieces: Sequence[tuple[BatchWrapper, FloatArray, NDArray[np.floating], BoolArray]],
) -> tuple[WrappedRows, BoolArray]:
    """`wrapper.apply(states, actions, free)` for each piece, as one set of rows (the pieces'
    rows in order): the rows of filters built alike (the same settings; with memory, each
    its own) presolved in one call. The first filter's `Presolving.presolve` decides every
    piece's valid rows, then each filter filters the rest of its own rows in its own order
    (`OrderedRows`). A presolved row depends on its state, its action and the filters'
    settings only, so each row is what its own `apply` gives it. Pieces whose filters do not
    all presolve at present are applied one by one."""
    forms = [wrapper.presolving() for wrapper, *_ in pieces]
    desired = np.concatenate([np.asarray(p[2], dtype=np.float64) for p in pieces])
    lead = forms[0]
    if lead is None or any(form is None for form in forms):
        return _joined([wrapper.apply(s, u, free) for wrapper, s, u, free in pieces])
    states = np.concatenate([p[1] for p in pieces])
    free = np.concatenate([p[3] for p in pieces])
    owner = np.repeat(np.arange(len(pieces)), [p[1].shape[0] for p in pieces])
    k = desired.shape[0]
    invalid = ~np.isfinite(desired.sum(axis=1))
    valid = np.flatnonzero(~invalid)
    u_actual = np.empty_like(desired)
    intervened = invalid.copy()
    infeasible = np.zeros(k, dtype=bool)
    correction = np.full(k, np.nan)
    held = np.zeros(k, dtype=bool)
    for i in np.flatnonzero(invalid):
        u_actual[i] = pieces[owner[i]][0].rta.backup(states[i])
    if valid.size:
        u_valid = desired[valid]
        u_pre, changed, decided = lead.presolve(states[valid], u_valid)
        u_actual[valid], intervened[valid] = u_pre, changed
        rest = valid[~decided]
        if rest.size:
            for piece in np.unique(owner[rest]).tolist():
                rows = rest[owner[rest] == piece]
                form = forms[piece]
                assert form is not None
                out, stopped = OrderedRows.filter_ordered(
                    form, states[rows], desired[rows], free[rows]
                )
                u_actual[rows], intervened[rows] = out.u_actual, out.intervened
                infeasible[rows], held[rows] = out.infeasible, stopped
        correction[valid] = np.sqrt(rows_dot(u_actual[valid] - u_valid))
    return WrappedRows(u_actual, intervened, infeasible, correction), held


def _joined(
    outcomes: Sequence[tuple[WrappedRows, BoolArray | None]],
) -> tuple[WrappedRows, BoolArray]:
    """Several `BatchWrapper.apply` outcomes (with `free`) as one set of rows."""
    fields = zip(*(rows for rows, _ in outcomes), strict=True)
    held = [h for _, h in outcomes if h is not None]
    assert len(held) == len(outcomes)
    return WrappedRows(*(np.concatenate(field) for field in fields)), np.concatenate(held)
