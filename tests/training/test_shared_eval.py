"""Evaluations of several trainings stepped together (`evaluation.evaluate_together`): each
training's rows are byte-identical to its evaluation alone, or with `forward: batched` (one
stacked forward pass for every training's policy) the same episodes up to rounding."""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest
import torch as th

from rta_ablation.rows import DETERMINISTIC_ACTIONS, SAMPLED_ACTIONS, EpisodeRow
from rta_ablation.training import apply_overrides
from rta_ablation.training import evaluation as evaluation_module
from rta_ablation.training.config import BATCHED_FORWARD, RunConfig
from rta_ablation.training.evaluation import Evaluator, evaluate_together
from tests.training.test_batched_eval import _bold_policy, _config, _csv
from tests.training.test_vector_eval import ACT3, FILTERS

SEEDS = (3, 4, 5)


def _trainings(env: str, algo: str, rtas: tuple[str, ...], steps: int) -> list[list[RunConfig]]:
    """Per seed, the runs of one training (they differ only by RTA)."""
    base = [_config(env, algo, rta, {"max_steps": steps, **ACT3}) for rta in rtas]
    return [[dataclasses.replace(c, seed=seed) for c in base] for seed in SEEDS]


def _prepare(
    configs: list[RunConfig], osqp_only: bool, forward: str, raw: bool = False
) -> Evaluator:
    evaluator = Evaluator.for_runs(configs)
    evaluator.forward = forward
    evaluator.raw_actions = raw
    if osqp_only:  # every intervening ASIF step goes to OSQP, whose warm start is memory
        for source, config in enumerate(configs, start=1):
            if config.rta.endswith("asif"):
                evaluator._env(source, 0).rta.projection_shortcut = False
    return evaluator


def _two_evaluations(play: Any, evaluators: list[Evaluator]) -> list[list[str]]:
    """Per evaluator, the CSV text of each run's rows over two evaluations in a row."""
    first = play("train", 0, 4)
    second = play("final", 64, 6)
    return [
        _csv(e, [a + b for a, b in zip(one, two, strict=True)])
        for e, one, two in zip(evaluators, first, second, strict=True)
    ]


@pytest.mark.parametrize(
    ("env", "algo", "forward", "osqp_only", "raw_first"),
    [
        ("docking2d", "sac", "per_row", False, False),
        ("docking3d", "ppo", "per_row", False, False),
        ("docking3d", "sac", "per_row", True, False),
        # The first training's actions unclipped, the others' clipped: each owner's own
        # post-processing, not one for all.
        ("docking2d", "ppo", "per_row", False, True),
    ],
)
def test_trainings_evaluated_together_get_their_rows_alone(
    env: str, algo: str, forward: str, osqp_only: bool, raw_first: bool
) -> None:
    trainings = _trainings(env, algo, ("none", *FILTERS), steps=120)
    models = [_bold_policy(configs[0]) for configs in trainings]

    def prepare(i: int, configs: list[RunConfig]) -> Evaluator:
        return _prepare(configs, osqp_only, forward, raw=raw_first and i == 0)

    alone = [prepare(i, c) for i, c in enumerate(trainings)]

    def one_by_one(phase: str, t: int, n: int) -> list[Any]:
        return [e.evaluate(m, phase, t, n) for e, m in zip(alone, models, strict=True)]

    expected = _two_evaluations(one_by_one, alone)

    together = [prepare(i, c) for i, c in enumerate(trainings)]
    pairs = list(zip(together, models, strict=True))
    got = _two_evaluations(lambda p, t, n: evaluate_together(pairs, p, t, n), together)
    assert got == expected
    # One plan stepped every training's episodes together.
    plans = [k for k, plan in together[0]._vector.items() if k[0] == "together" and plan]
    assert len(plans) == 1
    # The seeds' policies differ, so the comparison is not of one training three times.
    assert len({text for texts in expected for text in texts[:1]}) == len(SEEDS)
    if osqp_only:
        solves = [[e._env(s, 0).rta.qp.solves for s in (4, 5)] for e in (*alone, *together)]
        assert solves[: len(SEEDS)] == solves[len(SEEDS) :]
        assert min(min(s) for s in solves) > 100
    # The wall time went to the evaluators' own clocks.
    assert all(e.seconds > 0 for e in together)
    # Each memoryless filter (the simplexes) is one vector form for every training's rows.
    plan = together[0]._vector[plans[0]]
    for source, rta in enumerate(FILTERS, start=2):
        rules = [plan.filters[(owner, source)] for owner in range(len(SEEDS))]
        assert len({id(rule) for rule in rules}) == (1 if rta.endswith("simplex") else len(SEEDS))
        # Each ASIF keeps its own instance (its memory) and presolves with its alikes.
        if rta.endswith("asif"):
            assert len({rule.alike for rule in rules}) == 1 and rules[0].alike is not None


@pytest.mark.parametrize(
    ("env", "algo", "actions"),
    [
        ("docking2d", "ppo", DETERMINISTIC_ACTIONS),
        ("docking3d", "sac", DETERMINISTIC_ACTIONS),
        ("docking2d", "sac", SAMPLED_ACTIONS),
        ("docking3d", "ppo", SAMPLED_ACTIONS),
    ],
)
def test_batched_trainings_evaluated_together_run_one_stacked_pass(
    env: str, algo: str, actions: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    trainings = [
        [apply_overrides(c, {"evaluation.actions": actions}) for c in configs]
        for configs in _trainings(env, algo, ("none", *FILTERS), steps=120)
    ]
    models = [_bold_policy(configs[0]) for configs in trainings]
    # The first training's actions unclipped: each owner's own post-processing.
    raw = [algo == "ppo" and i == 0 for i in range(len(trainings))]

    def rows_of(forward: str, together: bool) -> list[list[EpisodeRow]]:
        evaluators = [
            _prepare(c, False, forward, raw=r) for c, r in zip(trainings, raw, strict=True)
        ]
        pairs = list(zip(evaluators, models, strict=True))
        if together:
            return _flat(evaluate_together(pairs, "train", 0, 4))
        return _flat([e.evaluate(m, "train", 0, 4) for e, m in pairs])

    stacked: list[int] = []
    found = evaluation_module._stacked_policy

    def spied(pairs: Any) -> Any:
        policy = found(pairs)
        stacked.append(policy is not None)
        return policy

    monkeypatch.setattr(evaluation_module, "_stacked_policy", spied)
    per_row = rows_of("per_row", together=False)
    alone = rows_of(BATCHED_FORWARD, together=False)
    got = rows_of(BATCHED_FORWARD, together=True)
    assert stacked == [True]  # one joint evaluation, through the stacked pass
    for expected in (alone, per_row):
        for a, b in zip(expected, got, strict=True):
            keys = ("rta", "seed", "phase", "eval_rta", "episode", "eval_seed", "actions")
            assert [getattr(a, k) for k in keys] == [getattr(b, k) for k in keys]
            assert (a.success, a.termination_reason, a.length) == (
                b.success,
                b.termination_reason,
                b.length,
            )
            assert abs(a.return_ - b.return_) <= 1e-6 * max(1.0, abs(a.return_))


def _flat(per_pair: list[list[list[EpisodeRow]]]) -> list[EpisodeRow]:
    return [row for per_run in per_pair for rows in per_run for row in rows]


def test_stacked_policies_compute_each_policys_own_actions() -> None:
    from rta_ablation.training.sb3_hooks import (
        deterministic_actor,
        gaussian_rows,
        stacked_actions,
        stacked_gaussians,
    )

    for env, algo in (("docking2d", "sac"), ("docking3d", "ppo")):
        configs = [c[0] for c in _trainings(env, algo, ("none",), steps=10)]
        policies = [_bold_policy(c).policy for c in configs]
        size = policies[0].observation_space.shape[0]
        counts = (3, 1, 5)  # uneven rows: the shorter owners padded
        rows = [th.randn(n, size, generator=th.Generator().manual_seed(n)) for n in counts]
        x = th.zeros(len(policies), max(counts), size)
        for k, r in enumerate(rows):
            x[k, : len(r)] = r
        with th.no_grad():
            acts = stacked_actions(policies)
            gauss = stacked_gaussians(policies)
            assert acts is not None and gauss is not None
            got = acts(x)
            means, stds = gauss(x)
            for k, (policy, r) in enumerate(zip(policies, rows, strict=True)):
                actor, dist = deterministic_actor(policy), gaussian_rows(policy)
                assert actor is not None and dist is not None
                assert th.allclose(got[k, : len(r)], actor(r), rtol=1e-5, atol=1e-6)
                mean, std = dist(r)
                assert th.allclose(means[k, : len(r)], mean, rtol=1e-5, atol=1e-6)
                assert th.allclose(stds[k, : len(r)], std, rtol=1e-5, atol=1e-6)
            # Each slice is its own policy's: the policies differ.
            assert not th.allclose(got[0, :1], got[1, :1], atol=1e-3)
    # Policies of different architectures have no stacked form.
    sac = _bold_policy(_trainings("docking2d", "sac", ("none",), 10)[0][0]).policy
    sac3 = _bold_policy(_trainings("docking3d", "sac", ("none",), 10)[0][0]).policy
    assert stacked_actions([sac, sac3]) is None
    assert stacked_gaussians([sac, sac3]) is None


def test_memoryless_filters_built_alike_share_a_vector_form_and_no_others() -> None:
    # Three trainings with the explicit simplex: two on the paper's profile, one on act3.
    base = _config("docking2d", "sac", "explicit_simplex", {"max_steps": 80, **ACT3})
    trainings = [
        [dataclasses.replace(base, seed=3)],
        [dataclasses.replace(base, seed=4, rta_profile="act3")],
        [dataclasses.replace(base, seed=5)],
    ]
    models = [_bold_policy(c[0]) for c in trainings]
    alone = [Evaluator.for_runs(c) for c in trainings]
    expected = [_csv(e, e.evaluate(m, "train", 0, 4)) for e, m in zip(alone, models, strict=True)]
    together = [Evaluator.for_runs(c) for c in trainings]
    got = evaluate_together(list(zip(together, models, strict=True)), "train", 0, 4)
    assert [_csv(e, rows) for e, rows in zip(together, got, strict=True)] == expected
    (plan,) = [v for k, v in together[0]._vector.items() if k[0] == "together" and v]
    ids = [id(plan.filters[(owner, 1)]) for owner in range(3)]
    assert ids[0] == ids[2] != ids[1]


def test_evaluators_that_cannot_share_a_plan_play_one_after_another() -> None:
    # The pendulum has no vector form; two trainings labelled alike would collide.
    base = _config("pendulum", "sac", "implicit_simplex", {})
    pendulum = [[dataclasses.replace(base, seed=seed)] for seed in SEEDS]
    models = [_bold_policy(c[0]) for c in pendulum]
    for trainings in (pendulum, [pendulum[0], pendulum[0]]):
        used = models[: len(trainings)]
        alone = [Evaluator.for_runs(c) for c in trainings]
        expected = [_csv(e, e.evaluate(m, "train", 0, 3)) for e, m in zip(alone, used, strict=True)]
        together = [Evaluator.for_runs(c) for c in trainings]
        got = evaluate_together(list(zip(together, used, strict=True)), "train", 0, 3)
        assert [_csv(e, rows) for e, rows in zip(together, got, strict=True)] == expected
        assert not any(k[0] == "together" and v for e in together for k, v in e._vector.items())
