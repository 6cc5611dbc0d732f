"""Batched evaluation: the same rows, byte for byte, as playing the episodes one by one."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm

from rta_ablation.rows import EpisodeRow, rows_to_csv
from rta_ablation.training import RunConfig, RunSpec, apply_overrides, resolve_config, train
from rta_ablation.training.config import NoiseConfig
from rta_ablation.training.evaluation import Evaluator
from rta_ablation.training.run import build_learner
from rta_ablation.training.run_folder import load_run_config
from tests.training.helpers import COUNTING, TIGHT_DOCKING, ppo_overrides, sac_overrides

# Short episodes that end at different times: the pendulum falls, the deputy runs out of
# fuel (Δv budget) after a number of steps that depends on its thrust.
ENV_OVERRIDES: dict[str, dict[str, Any]] = {
    "pendulum": {"max_steps": 30},
    "docking2d": {"max_steps": 30, "max_delta_v": 1.0},
    "docking3d": {"max_steps": 30, "max_delta_v": 1.0},
}
CASES = [
    ("pendulum", "ppo", "implicit_simplex"),
    ("pendulum", "sac", "implicit_simplex"),
    ("docking2d", "ppo", "explicit_simplex"),
    ("docking2d", "sac", "implicit_simplex"),
    ("docking3d", "ppo", "implicit_simplex"),
    ("docking3d", "sac", "explicit_simplex"),
]


def _config(env: str, algo: str, rta: str, env_overrides: dict[str, Any]) -> RunConfig:
    make = ppo_overrides if algo == "ppo" else sac_overrides
    extra = {} if algo == "ppo" else {"sac.buffer_size": 1000}
    overrides = make(env_overrides=env_overrides, **extra)
    config, _ = resolve_config(RunSpec(env=env, algo=algo, rta=rta, seed=3, overrides=overrides))
    return config


def _bold_policy(config: RunConfig) -> BaseAlgorithm:
    """An untrained model whose mean actions vary with the observation and reach beyond the
    bounds at times (so PPO's clipped and raw actions differ).

    With these policies a batched forward pass (SB3's `predict` on the stacked observations)
    changes the rows of every case below: the tests see a last-bit difference."""
    model = build_learner(config).model
    policy: Any = model.policy
    head = policy.action_net if config.algo == "ppo" else policy.actor.mu
    generator = th.Generator().manual_seed(0)
    scale = 1.5 * float(model.action_space.high.max()) / head.weight.shape[1] ** 0.5
    with th.no_grad():
        head.weight.copy_(scale * th.randn(head.weight.shape, generator=generator))
        head.bias.zero_()
    return model


def _csv(evaluator: Evaluator, per_run: Sequence[Sequence[EpisodeRow]]) -> list[str]:
    return [rows_to_csv(rows, evaluator.components) for rows in per_run]


def _both_ways(
    configs: Sequence[RunConfig],
    model: BaseAlgorithm,
    raw_actions: bool,
    episodes: int = 5,
    noise: NoiseConfig | None = None,
) -> Iterator[tuple[list[str], list[list[EpisodeRow]]]]:
    """Per mode (sequential, then batched), the CSV text and rows of each run over two
    evaluations in a row (the second reuses the envs of the first)."""
    for batched in (False, True):
        evaluator = Evaluator.for_runs(configs, raw_actions=raw_actions, noise=noise)
        evaluator.batched = batched
        first = evaluator.evaluate(model, "train", 0, episodes - 2)
        second = evaluator.evaluate(model, "final", 64, episodes)
        per_run = [a + b for a, b in zip(first, second, strict=True)]
        yield _csv(evaluator, per_run), per_run


@pytest.mark.parametrize("raw_actions", [False, True], ids=["predict", "raw"])
@pytest.mark.parametrize(("env", "algo", "rta"), CASES, ids=[f"{e}-{a}" for e, a, _ in CASES])
def test_batched_rows_equal_sequential_rows(
    env: str, algo: str, rta: str, raw_actions: bool
) -> None:
    config = _config(env, algo, rta, ENV_OVERRIDES[env])
    model = _bold_policy(config)
    (sequential, rows), (batched, _) = _both_ways([config], model, raw_actions)
    assert batched == sequential
    (own,) = rows
    assert [r.eval_rta for r in own] == [True] * 3 + [False] * 3 + [True] * 5 + [False] * 5
    # Episodes drop out of the batch at different times.
    assert len({r.length for r in own if not r.eval_rta}) > 1
    assert any(r.interventions for r in own)


NOISE = NoiseConfig(label="all", obs_std=0.05, action_std=0.3, params={"mass": 1.2}, seed=4)
"""Every kind of noise at once (pendulum and docking both have a `mass`)."""


@pytest.mark.parametrize(
    ("env", "algo", "rta"), CASES[::2], ids=[f"{e}-{a}" for e, a, _ in CASES[::2]]
)
def test_batched_rows_equal_sequential_rows_under_noise(env: str, algo: str, rta: str) -> None:
    config = _config(env, algo, rta, ENV_OVERRIDES[env])
    model = _bold_policy(config)
    (sequential, rows), (batched, _) = _both_ways([config], model, False, noise=NOISE)
    assert batched == sequential
    assert {r.noise.label if r.noise else None for r in rows[0]} == {"all"}
    (nominal, _), _ = _both_ways([config], model, False)
    assert sequential != nominal


def test_filters_with_memory_keep_their_rows_under_noise() -> None:
    overrides = {**TIGHT_DOCKING, "max_steps": 40}
    configs = [_config("docking2d", "ppo", rta, overrides) for rta in ("implicit_asif", COUNTING)]
    model = _bold_policy(configs[0])
    (sequential, rows), (batched, _) = _both_ways(configs, model, False, episodes=4, noise=NOISE)
    assert batched == sequential
    assert all(sum(r.interventions for r in own) > 0 for own in rows)


def test_filters_with_memory_keep_their_rows_and_every_run_its_order() -> None:
    # Four runs sharing one policy. The counting filter's actions depend on every call it
    # made before, and the implicit ASIF's QP solver keeps its warm start: neither promises
    # to be memoryless, so their episodes must keep the sequential order on one instance.
    overrides = {**TIGHT_DOCKING, "max_steps": 40}
    rtas = ("implicit_asif", COUNTING, "explicit_simplex", "none")
    configs = [_config("docking2d", "ppo", rta, overrides) for rta in rtas]
    model = _bold_policy(configs[0])
    (sequential, rows), (batched, _) = _both_ways(configs, model, raw_actions=False, episodes=6)
    assert batched == sequential
    order = [
        *((True, i) for i in range(4)),
        *((False, i) for i in range(4)),
        *((True, i) for i in range(6)),
        *((False, i) for i in range(6)),
    ]
    for rta, own in zip(rtas[:3], rows[:3], strict=True):
        assert [(r.eval_rta, r.episode) for r in own] == order
        assert {r.rta for r in own} == {rta}
        assert sum(r.interventions for r in own) > 0
    assert [(r.eval_rta, r.rta) for r in rows[3]] == [(False, "none")] * 10


def test_batched_rows_equal_sequential_rows_with_several_torch_threads() -> None:
    config = _config("docking3d", "ppo", "explicit_simplex", ENV_OVERRIDES["docking3d"])
    model = _bold_policy(config)
    threads = th.get_num_threads()
    th.set_num_threads(2)
    try:
        (sequential, _), (batched, _) = _both_ways([config], model, raw_actions=False)
    finally:
        th.set_num_threads(threads)
    assert batched == sequential


@pytest.mark.parametrize(
    "spec",
    [
        {"env": "pendulum", "algo": "ppo", "rta": "implicit_simplex", "config": "baseline"},
        {"env": "docking2d", "algo": "sac", "rta": "implicit_asif", "config": "rta_punishment"},
    ],
    ids=["ppo", "sac"],
)
def test_a_training_writes_the_same_files_either_way(tmp_path: Path, spec: dict[str, str]) -> None:
    env_overrides = ENV_OVERRIDES[spec["env"]]
    make = ppo_overrides if spec["algo"] == "ppo" else sac_overrides
    texts = {}
    for batched in (False, True):
        overrides = make(env_overrides=env_overrides, **{"evaluation.batched": batched})
        if spec["algo"] == "sac":
            overrides["sac.buffer_size"] = 1000
        result = train(RunSpec(out_dir=tmp_path / str(batched), overrides=overrides, **spec))
        assert load_run_config(result.run_dir).evaluation.batched is batched
        texts[batched] = [
            (result.run_dir / name).read_text() for name in ("train_eval.csv", "final_eval.csv")
        ]
    assert texts[True] == texts[False]


@pytest.mark.parametrize(
    ("env", "algo", "activation", "n"),
    [
        ("docking3d", "ppo", "tanh", 6),
        ("docking3d", "ppo", "relu", 6),
        ("docking3d", "sac", "relu", 6),
        ("docking3d", "sac", "tanh", 6),
        # 4 inputs and 1 to 40 rows: layers the stacked product computes (`stacked_rows`).
        ("docking2d", "sac", "relu", 1),
        ("docking2d", "sac", "relu", 40),
        ("docking2d", "ppo", "tanh", 40),
    ],
)
def test_the_lean_actor_is_sb3s_deterministic_prediction_row_by_row(
    env: str, algo: str, activation: str, n: int
) -> None:
    from rta_ablation.training.sb3_hooks import deterministic_actor, deterministic_rows

    config = _config(env, algo, "none", {"max_steps": 5})
    config = apply_overrides(config, {f"{algo}.activation": activation})
    model = _bold_policy(config)
    actor = deterministic_actor(model.policy)
    rows = deterministic_rows(model.policy)
    assert actor is not None and rows is not None
    size = model.observation_space.shape[0]
    obs = th.as_tensor(np.random.default_rng(0).normal(size=(n, size)).astype(np.float32))
    for _ in range(2):
        with th.no_grad():
            predicted = [model.policy._predict(row, deterministic=True) for row in obs.split(1)]
            for row, expected in zip(obs.split(1), predicted, strict=True):
                assert th.equal(actor(row), expected)
            # The batch form: each row on its own, bitwise the same; the input is unchanged.
            before = obs.clone()
            assert th.equal(rows(obs), th.cat(predicted))
            assert th.equal(obs, before)
            # Parameters change in place (as an optimizer step does): the actor follows.
            for parameter in model.policy.parameters():
                parameter.mul_(1.1)


def test_stacked_rows_are_each_rows_own_product_wherever_found_exact() -> None:
    from rta_ablation.training.sb3_hooks import stacked_is_exact, stacked_rows

    generator = th.Generator().manual_seed(11)
    for size_in, size_out in [(3, 64), (4, 64), (6, 64), (64, 64), (64, 2), (256, 256), (256, 3)]:
        weight = th.randn(size_out, size_in, generator=generator) * 0.2
        bias = th.randn(size_out, generator=generator)
        for n in (1, 2, 9, 40, 200):
            # Other values than the check's, a strided input too (the kernel, not the data,
            # decides the rounding).
            wide = th.randn(n, 2 * size_in, generator=generator) * 30.0
            for rows in (wide[:, :size_in].contiguous(), wide[:, size_in:]):
                exact = stacked_is_exact(size_in, size_out, n)
                expected = th.stack([th.addmv(bias, weight, row) for row in rows.unbind(0)])
                got = stacked_rows(bias, weight, rows)
                if exact:
                    assert th.equal(got, expected), (size_in, size_out, n)
                else:  # only rounding tells them apart
                    assert th.allclose(got, expected, rtol=1e-5, atol=1e-4)
