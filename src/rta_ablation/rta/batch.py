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

from collections.abc import Callable, Sequence
from contextlib import AbstractContextManager
from typing import Any, NamedTuple, Protocol, runtime_checkable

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

        def decide(s: FloatArray, u: FloatArray, valid: Any) -> tuple[FilteredRows, Any]:
            if free is None:
                return self.rows.filter_rows(s, u), None
            assert self.ordered is not None
            return self.ordered.filter_ordered(s, u, free[valid])

        backup = self.rta.backup
        return _wrapped(states, actions, lambda i: backup(states[i]), decide, free is not None)


def _wrapped(
    states: FloatArray,
    actions: NDArray[np.floating],
    backup: Callable[[int], FloatArray],
    decide: Callable[[FloatArray, FloatArray, Any], tuple[FilteredRows, BoolArray | None]],
    ordered: bool,
) -> tuple[WrappedRows, BoolArray | None]:
    """`RTAWrapper`'s rules for k rows: row i with a non-finite desired action gets
    `backup(i)`; the valid rows (an index) go to `decide(states, actions, index)`, which
    gives their outcomes and, when `ordered`, the held rows (else None)."""
    u_desired = np.asarray(actions, dtype=np.float64)
    k = u_desired.shape[0]
    invalid = ~np.isfinite(u_desired.sum(axis=1))
    # Every row is valid but for a diverging policy: then only the valid ones are
    # filtered (a slice keeps the common case free of copies).
    valid = np.flatnonzero(~invalid) if invalid.any() else slice(None)
    u_actual = np.empty_like(u_desired)
    intervened = invalid.copy()
    infeasible = np.zeros(k, dtype=bool)
    correction = np.full(k, np.nan)
    held = np.zeros(k, dtype=bool) if ordered else None
    for i in np.flatnonzero(invalid):
        u_actual[i] = backup(int(i))
    if not invalid.all():
        out, stopped = decide(states[valid], u_desired[valid], valid)
        u_actual[valid] = out.u_actual
        intervened[valid] = out.intervened
        infeasible[valid] = out.infeasible
        correction[valid] = np.sqrt(rows_dot(out.u_actual - u_desired[valid]))
        if held is not None:
            held[valid] = stopped
    return WrappedRows(u_actual, intervened, infeasible, correction), held


def filter_left(
    forms: Sequence[OrderedRows],
    owner: NDArray[np.intp],
    states: FloatArray,
    u_desired: FloatArray,
    free: BoolArray,
    presolved: Presolved,
) -> tuple[FilteredRows, BoolArray]:
    """The outcomes of presolved rows (`Presolving.presolve`) and the held rows: each row
    the presolve left goes to its owner's form (`forms[owner[i]]`), in order, as
    `OrderedRows.filter_ordered`."""
    u_actual, intervened, decided = presolved
    k = states.shape[0]
    infeasible = np.zeros(k, dtype=bool)
    held = np.zeros(k, dtype=bool)
    rest = np.flatnonzero(~decided)
    if rest.size:
        owners = owner[rest]
        for piece in np.unique(owners).tolist():
            rows = rest[owners == piece]
            out, stopped = OrderedRows.filter_ordered(
                forms[piece], states[rows], u_desired[rows], free[rows]
            )
            u_actual[rows], intervened[rows] = out.u_actual, out.intervened
            infeasible[rows], held[rows] = out.infeasible, stopped
    return FilteredRows(u_actual, intervened, infeasible), held


def apply_together(
    pieces: Sequence[tuple[BatchWrapper, FloatArray, NDArray[np.floating], BoolArray]],
) -> tuple[WrappedRows, BoolArray]:
    """`wrapper.apply(states, actions, free)` for each piece, as one set of rows (the pieces'
    rows in order): the rows of filters built alike (the same settings; with memory, each
    its own) presolved in one call. The first filter's `Presolving.presolve` decides every
    piece's valid rows, then each filter filters the rest of its own rows in its own order
    (`filter_left`). A presolved row depends on its state, its action and the filters'
    settings only, so each row is what its own `apply` gives it. Pieces whose filters do not
    all presolve at present are applied one by one."""
    forms = [wrapper.presolving() for wrapper, *_ in pieces]
    present = [form for form in forms if form is not None]
    if len(present) < len(forms):
        return _joined([wrapper.apply(s, u, free) for wrapper, s, u, free in pieces])
    states = np.concatenate([p[1] for p in pieces])
    free = np.concatenate([p[3] for p in pieces])
    owner = np.repeat(np.arange(len(pieces)), [p[1].shape[0] for p in pieces])
    lead = present[0]
    orders = [form for form in present if isinstance(form, OrderedRows)]
    assert len(orders) == len(present)  # a presolving form is an ordered one

    def decide(s: FloatArray, u: FloatArray, valid: Any) -> tuple[FilteredRows, BoolArray]:
        return filter_left(orders, owner[valid], s, u, free[valid], lead.presolve(s, u))

    rows, held = _wrapped(
        states,
        np.concatenate([p[2] for p in pieces]),
        lambda i: pieces[owner[i]][0].rta.backup(states[i]),
        decide,
        ordered=True,
    )
    assert held is not None
    return rows, held


def _joined(
    outcomes: Sequence[tuple[WrappedRows, BoolArray | None]],
) -> tuple[WrappedRows, BoolArray]:
    """Several `BatchWrapper.apply` outcomes (with `free`) as one set of rows."""
    fields = zip(*(rows for rows, _ in outcomes), strict=True)
    held = [h for _, h in outcomes if h is not None]
    assert len(held) == len(outcomes)
    return WrappedRows(*(np.concatenate(field) for field in fields)), np.concatenate(held)
