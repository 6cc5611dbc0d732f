"""Evaluation episodes stepped as arrays: the envs' and filters' vector forms in lockstep.

`Evaluator` plays an evaluation here when every env it plays declares a vector form
(`envs.batch`). The policy acts on all running episodes in one call (as in the batched
evaluation), then each env source steps its episodes as one array: its filter's vector
form (`rta.batch`; a filter without one is called row by row), the RTA wrapper's rules
(`rta.batch.BatchWrapper`), the env's vector step and the episodes' running sums, all
elementwise. Every row is bitwise the row the sequential evaluation writes (tested over
thousands of steps per env and filter).
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np

from rta_ablation.envs.batch import EnvBatch, env_batch
from rta_ablation.envs.interface import INTERVENTION_TERM
from rta_ablation.rows import EpisodeRow
from rta_ablation.rta import RTAWrapper, memoryless
from rta_ablation.rta.batch import BatchWrapper, apply_together, state_guarded


@dataclass
class _Filtered:
    """An env source whose episodes run under a filter stepped as arrays: its rules for
    rows. `ordered`: a filter with memory that guards it (`rta.batch.OrderedRows`), whose
    episodes step in lockstep but use its memory in the sequential order."""

    wrapper: BatchWrapper
    penalty: float
    penalty_in_return: bool
    ordered: bool = False
    alike: Hashable | None = None
    """For an ordered filter: a key equal for the sources whose filters were built from the
    same settings (`vector_plan`'s `same_filter`), whose rows a lockstep presolves in one
    call (`rta.batch.apply_together`); None: its rows go alone."""


@dataclass
class VectorPlan:
    """How an evaluation's sources step: the one vector plant their episodes share, each
    vector source's filter (None: no RTA), and the sources stepped one episode at a time
    (a filter that is neither `memoryless` nor guards its memory plays its episodes in order
    on one instance, so it never has more than one running: nothing to gain from
    arrays)."""

    batch: EnvBatch
    filters: dict[Hashable, _Filtered | None]
    scalar: set[Hashable]

    def ordered(self, source: Hashable) -> bool:
        """Whether `source` steps as arrays under a filter with memory (one lane per
        episode, all sharing the source's first instance)."""
        rule = self.filters.get(source)
        return rule is not None and rule.ordered


def vector_plan(
    envs: Mapping[Hashable, gym.Env[Any, Any]],
    same_filter: Mapping[Hashable, Hashable] | None = None,
) -> VectorPlan | None:
    """The plan for the sources `envs` (each source's first instance: bare, or under one
    enabled RTA wrapper), or None when they cannot share one vector plant: some env without
    a vector form, or sources on plants with different parameters.

    `same_filter`: per source, a key equal for sources whose filters were built from the
    same settings (the filter, its profile and parameters, the env it models). Sources
    whose `memoryless` filters have equal keys, on the same wrapper rules, share one vector
    form: their rows are filtered in one call. A memoryless filter's results depend on its
    arguments only, and two filters built from the same settings are the same function, so
    each row is what its own filter gives it. Filters with memory keep one instance each;
    those with equal keys presolve their rows in one call (`rta.batch.apply_together`),
    the part of a filter's work that does not use its memory."""
    plant: Any = None
    batch: EnvBatch | None = None
    filters: dict[Hashable, _Filtered | None] = {}
    scalar: set[Hashable] = set()
    shared: dict[Hashable, _Filtered] = {}
    for index, env in envs.items():
        inner = env
        if isinstance(env, RTAWrapper):
            if not env.enabled or env.predict:
                return None
            inner = env.env
        base = inner.unwrapped
        params = getattr(base, "params", None)
        if plant is None:
            batch = env_batch(inner)
            if batch is None or params is None:
                return None
            plant = (type(base), params)
        elif (type(base), params) != plant or env_batch(inner) is None:
            return None
        if not isinstance(env, RTAWrapper):
            filters[index] = None
        elif memoryless(env.rta):
            key = None if same_filter is None else same_filter.get(index)
            share = None if key is None else (key, env._penalty, env._penalty_in_return)
            rule = shared.get(share) if share is not None else None
            if rule is None:
                rule = _Filtered(BatchWrapper(env.rta), env._penalty, env._penalty_in_return)
                if share is not None:
                    shared[share] = rule
            filters[index] = rule
        elif state_guarded(env.rta):
            key = None if same_filter is None else same_filter.get(index)
            alike = None if key is None else (key, env._penalty, env._penalty_in_return)
            filters[index] = _Filtered(
                BatchWrapper(env.rta), env._penalty, env._penalty_in_return, True, alike
            )
        else:
            scalar.add(index)
    assert batch is not None  # `envs` is never empty
    return VectorPlan(batch, filters, scalar)


class _Sums:
    """The running sums of every lane's episode, one array entry per lane, each added in
    the order `evaluation._Tally` adds it."""

    def __init__(self, lanes: int, components: Sequence[str]) -> None:
        self.sums = {name: np.zeros(lanes) for name in components}
        self.total = np.zeros(lanes)
        self.correction = np.zeros(lanes)
        self.length = np.zeros(lanes, dtype=np.int64)
        self.violations = np.zeros(lanes, dtype=np.int64)
        self.interventions = np.zeros(lanes, dtype=np.int64)
        self.infeasible = np.zeros(lanes, dtype=np.int64)
        self.worst = np.full(lanes, np.inf)

    def fields(self, j: int, success: bool, reason: str | None) -> dict[str, Any]:
        """The `EpisodeRow` fields of lane `j`'s finished episode."""
        return {
            "return_": float(self.total[j]),
            "length": int(self.length[j]),
            "success": bool(success),
            "interventions": int(self.interventions[j]),
            "violations": int(self.violations[j]),
            "correction": float(self.correction[j] / self.length[j]),
            "infeasible": int(self.infeasible[j]),
            "termination_reason": str(reason),
            "worst_constraint": float(self.worst[j]),
            "components": {k: float(v[j]) for k, v in self.sums.items()},
        }


class _Filtering(NamedTuple):
    """What the filters did to a lockstep's array rows: intervened, their penalty and
    whether it enters the return."""

    intervened: np.ndarray
    penalty: np.ndarray
    in_return: np.ndarray

    @classmethod
    def zeros(cls, k: int) -> _Filtering:
        """k rows, nothing done to them yet."""
        return cls(np.zeros(k, dtype=bool), np.zeros(k), np.zeros(k, dtype=bool))

    def rows(self, keep: np.ndarray) -> _Filtering:
        """Only the rows `keep`."""
        return _Filtering(*(values[keep] for values in self))


def play_vectorised(
    lanes: Sequence[Any],
    plan: VectorPlan,
    components: Sequence[str],
    policy: Callable[[Sequence[Any]], np.ndarray],
    make_row: Callable[[Any, dict[str, Any]], EpisodeRow],
    scalar_row: Callable[[Any], EpisodeRow],
) -> dict[Any, EpisodeRow]:
    """Play every lane's episodes to the end; the rows by episode.

    Args:
        lanes: `evaluation._Lane`s; a lane's `source` indexes the plan's sources.
        plan: see `vector_plan`.
        components: the reward components the rows sum.
        policy: the actions (k × action) of the running lanes, in order.
        make_row: the row of a vector lane's finished episode from its sums' fields.
        scalar_row: the row of a scalar lane's finished episode (from its own tally).
    """
    vector = [j for j, lane in enumerate(lanes) if lane.source not in plan.scalar]
    slot = {j: k for k, j in enumerate(vector)}  # lane -> its row of the plant and sums
    sums = _Sums(len(vector), components)
    rules = [plan.filters[lanes[j].source] for j in vector]  # per slot: its filter or None
    rows: dict[Any, EpisodeRow] = {}

    def start(j: int) -> bool:
        lane = lanes[j]
        if not lane.start_next(components):
            return False
        if j in slot:
            k = slot[j]
            plan.batch.start(k, lane.env)
            for values in (*sums.sums.values(), sums.total, sums.correction):
                values[k] = 0.0
            for counts in (sums.length, sums.violations, sums.interventions, sums.infeasible):
                counts[k] = 0
            sums.worst[k] = np.inf
        return True

    def filter_arrays(ids: list[int], u: np.ndarray) -> tuple[list[int], _Filtering]:
        """Filter the desired actions `u` of the array lanes `ids` in place: the positions
        of the lanes held back (see `rta.batch.OrderedRows`; their rows are left out) and
        what the filters did to each row."""
        ks = np.array([slot[j] for j in ids], dtype=np.intp)
        out = _Filtering.zeros(len(ids))
        groups: dict[int, list[int]] = {}
        for position, kk in enumerate(ks.tolist()):
            rule = rules[kk]
            if rule is not None:
                groups.setdefault(id(rule), []).append(position)
        held: list[int] = []
        calls: dict[Hashable, list[tuple[np.ndarray, _Filtered, np.ndarray | None]]] = {}
        for positions in groups.values():
            where = np.array(positions, dtype=np.intp)
            rule = rules[int(ks[where[0]])]
            assert rule is not None
            free = None
            if rule.ordered:
                # The earliest running episode of the filter may use its memory. A lane
                # held at its last step and still not the earliest would be held again
                # (its state and action have not changed): it waits without a call.
                order = [lanes[ids[p]].episode.index for p in positions]
                free = np.array(order) == min(order)
                if waiting:
                    again = np.array([ids[p] in waiting for p in positions]) & ~free
                    held += where[again].tolist()
                    where, free = where[~again], free[~again]
                    if not where.size:
                        continue
            family = rule.alike if rule.alike is not None else id(rule)
            calls.setdefault(family, []).append((where, rule, free))
        results = []
        for members in calls.values():
            where, rule, free = members[0]
            stopped: np.ndarray | None
            if len(members) > 1:  # only ordered filters have a family: each has its `free`
                pieces = []
                for at, member, own in members:
                    assert own is not None
                    pieces.append((member.wrapper, plan.batch.states(ks[at]), u[at], own))
                where = np.concatenate([at for at, _, _ in members])
                got, stopped = apply_together(pieces)
            else:
                got, stopped = rule.wrapper.apply(plan.batch.states(ks[where]), u[where], free)
            if stopped is not None and stopped.any():
                held += where[stopped].tolist()
            results.append((where, rule, got, stopped))
        for where, rule, got, stopped in results:
            go = slice(None) if stopped is None or not stopped.any() else ~stopped
            at = where[go]
            u[at] = got.u_actual[go]
            out.intervened[at] = got.intervened[go]
            out.penalty[at] = rule.penalty
            out.in_return[at] = rule.penalty_in_return
            sel = ks[at]
            sums.interventions[sel] += got.intervened[go]
            sums.infeasible[sel] += got.infeasible[go]
            sums.correction[sel] += got.correction[go]
        return held, out

    def step_arrays(ids: list[int], actions: np.ndarray) -> tuple[list[int], list[int]]:
        """Step the array lanes `ids` with their desired `actions`: the lanes that ended,
        and those held back (not stepped)."""
        u = np.asarray(actions, dtype=np.float64)
        held, filtering = filter_arrays(ids, u)
        kept_back = [ids[p] for p in held]
        if held:
            keep = np.ones(len(ids), dtype=bool)
            keep[held] = False
            ids = [j for j, kept in zip(ids, keep.tolist(), strict=True) if kept]
            u, filtering = u[keep], filtering.rows(keep)
            if not ids:
                return [], kept_back
        intervened, penalty, in_return = filtering
        ks = np.array([slot[j] for j in ids], dtype=np.intp)
        step = plan.batch.step(ks, u)
        rewards, parts = step.rewards, step.components
        if intervened.any():
            parts = dict(parts)
            parts[INTERVENTION_TERM] = np.where(intervened, penalty, parts[INTERVENTION_TERM])
            rewards = np.where(intervened & in_return, rewards + penalty, rewards)
        sums.total[ks] += rewards
        sums.length[ks] += 1
        for name, values in parts.items():
            sums.sums[name][ks] += values
        sums.violations[ks] += step.violation
        sums.worst[ks] = np.minimum(sums.worst[ks], step.constraints.min(axis=1))
        done = np.flatnonzero(step.terminated | step.truncated).tolist()
        for row, j in enumerate(ids):
            lanes[j].obs = step.observations[row]
        for row in done:
            j = ids[row]
            fields = sums.fields(slot[j], step.success[row], step.reasons[row])
            rows[lanes[j].episode] = make_row(lanes[j], fields)
        return [ids[row] for row in done], kept_back

    started = [j for j in range(len(lanes)) if start(j)]
    arrays = [j for j in started if j in slot]  # running lanes stepped as arrays
    alone = [j for j in started if j not in slot]  # running lanes stepped through their env
    pending: dict[int, np.ndarray] = {}  # held lanes' actions, kept for their next step
    waiting: set[int] = set()  # the lanes held at the last lockstep
    while arrays or alone:
        need = [j for j in arrays + alone if j not in pending]
        if need:
            # Each action is computed once: a held lane keeps its own (sampled actions
            # draw from the episode's noise stream).
            for j, action in zip(need, policy([lanes[j] for j in need]), strict=True):
                pending[j] = action
        ended: list[int] = []
        for j in alone:
            if lanes[j].step(pending.pop(j)):
                ended.append(j)
                rows[lanes[j].episode] = scalar_row(lanes[j])
        if arrays:
            done, held = step_arrays(arrays, np.array([pending[j] for j in arrays]))
            waiting.clear()
            waiting.update(held)
            for j in arrays:
                if j not in waiting:
                    del pending[j]
            ended += done
        if ended:
            over = {j for j in ended if not start(j)}
            arrays = [j for j in arrays if j not in over]
            alone = [j for j in alone if j not in over]
    return rows
