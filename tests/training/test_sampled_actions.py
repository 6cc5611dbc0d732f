"""Evaluation with sampled actions: SB3's Gaussian draw, seeded per episode, batched or not."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th
from scipy import stats

from rta_ablation.rows import ACTIONS_COLUMN, SAMPLED_ACTIONS
from rta_ablation.training import RunSpec, train
from rta_ablation.training.evaluation import Evaluator, _SampledActions, action_noise
from rta_ablation.training.run import build_learner
from rta_ablation.training.run_folder import load_run_config
from rta_ablation.training.schema import TrainingConfigError, apply_overrides, to_dict
from tests.training.helpers import ppo_overrides, sac_overrides
from tests.training.test_batched_eval import (
    CASES,
    ENV_OVERRIDES,
    _bold_policy,
    _both_ways,
    _config,
)


def _sampled(env: str, algo: str, rta: str):  # type: ignore[no-untyped-def]
    config = _config(env, algo, rta, ENV_OVERRIDES[env])
    return config, apply_overrides(config, {"evaluation.actions": "sampled"})


@pytest.mark.parametrize("raw_actions", [False, True], ids=["predict", "raw"])
@pytest.mark.parametrize(("env", "algo", "rta"), CASES, ids=[f"{e}-{a}" for e, a, _ in CASES])
def test_sampled_rows_are_the_same_batched_or_not(
    env: str, algo: str, rta: str, raw_actions: bool
) -> None:
    deterministic, sampled = _sampled(env, algo, rta)
    model = _bold_policy(deterministic)
    (sequential, rows), (batched, _) = _both_ways([sampled], model, raw_actions)
    assert batched == sequential
    assert {r.actions for r in rows[0]} == {SAMPLED_ACTIONS}
    assert sequential[0].splitlines()[0].split(",")[20] == ACTIONS_COLUMN
    (plain, plain_rows), _ = _both_ways([deterministic], model, raw_actions)
    assert ACTIONS_COLUMN not in plain[0].splitlines()[0].split(",")
    # Sampling changes the episodes, and drawing it twice gives the same rows.
    assert [r.return_ for r in rows[0]] != [r.return_ for r in plain_rows[0]]
    (again, _), _ = _both_ways([sampled], model, raw_actions)
    assert again == sequential


def test_an_episode_plays_the_same_noise_with_every_filter_and_without() -> None:
    # An episode in which the explicit simplex never intervenes plays exactly the episode
    # without RTA only when both draw the same noise.
    overrides = {**ENV_OVERRIDES["docking2d"], "max_steps": 12}
    _, sampled = _sampled("docking2d", "ppo", "explicit_simplex")
    sampled = apply_overrides(sampled, {"env_overrides": overrides})
    model = build_learner(sampled).model
    policy: Any = model.policy
    with th.no_grad():  # small thrusts around 0: the filter rarely meets its boundary
        policy.action_net.weight.zero_()
        policy.log_std.fill_(-3.0)
    evaluator = Evaluator.for_runs([sampled])
    rows = evaluator.evaluate(model, "final", 0, 6)[0]
    with_rta = {r.episode: r for r in rows if r.eval_rta}
    without = {r.episode: r for r in rows if not r.eval_rta}
    same = [i for i in with_rta if with_rta[i].interventions == 0]
    assert same, "some episode must pass every action"
    for i in same:
        assert with_rta[i].return_ == without[i].return_
        assert with_rta[i].length == without[i].length


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_the_draws_follow_sb3s_own_sampling(algo: str) -> None:
    # The sampler's actions at one observation and SB3's `predict(deterministic=False)` at
    # the same observation are draws of one distribution (two-sample Kolmogorov-Smirnov per
    # action component), and the sampler's mean is the deterministic action's neighbourhood.
    config = _config("docking2d", algo, "none", {"max_steps": 5})
    model = _bold_policy(config)
    obs = np.array([0.3, -0.2, 0.1, 0.05], dtype=np.float32)
    sampler = _SampledActions(model, raw_actions=False)  # clipped as `predict` clips PPO's
    rng = action_noise(7)
    ours = np.stack([sampler([obs], [rng])[0] for _ in range(3000)])
    th.manual_seed(11)
    theirs = np.stack([model.predict(obs, deterministic=False)[0] for _ in range(3000)])
    for k in range(ours.shape[1]):
        assert stats.ks_2samp(ours[:, k], theirs[:, k]).pvalue > 1e-3
        assert np.unique(ours[:, k]).size > 100  # a spread, not a point
    # A shifted copy is told apart: the test can fail.
    assert stats.ks_2samp(ours[:, 0] + 0.1, theirs[:, 0]).pvalue < 1e-3


def test_sampled_evaluation_leaves_training_unchanged(tmp_path: Path) -> None:
    # The same SAC training evaluated both ways: bitwise the same model, other rows.
    texts, params = {}, {}
    for mode in ("deterministic", "sampled"):
        overrides = sac_overrides(
            env_overrides=ENV_OVERRIDES["pendulum"],
            **{"sac.buffer_size": 1000, "evaluation.actions": mode},
        )
        result = train(
            RunSpec(
                env="pendulum",
                algo="sac",
                rta="implicit_simplex",
                config="rta_punishment",
                seed=5,
                out_dir=tmp_path / mode,
                overrides=overrides,
            )
        )
        config = load_run_config(result.run_dir)
        assert config.evaluation.actions == mode
        stored = (result.run_dir / "config.yaml").read_text()
        assert f"actions: {mode}" in stored  # every default recorded
        texts[mode] = (result.run_dir / "train_eval.csv").read_text()
        from stable_baselines3 import SAC

        model = SAC.load(result.run_dir / "model.zip", device="cpu")
        params[mode] = [p.detach().clone() for p in model.policy.parameters()]
    assert texts["deterministic"] != texts["sampled"]
    assert all(th.equal(a, b) for a, b in zip(*params.values(), strict=True))


def test_a_deterministic_run_keeps_its_id_and_a_bad_mode_is_named() -> None:
    config = _config("pendulum", "ppo", "implicit_simplex", {"max_steps": 5})
    assert "actions" not in to_dict(config)["evaluation"]
    assert to_dict(config, omit=False)["evaluation"]["actions"] == "deterministic"
    with pytest.raises(TrainingConfigError, match=r"evaluation.actions must be one of"):
        apply_overrides(config, {"evaluation.actions": "random"})


def test_ppo_training_under_sampled_evaluation_writes_the_column(tmp_path: Path) -> None:
    overrides = ppo_overrides(
        env_overrides=ENV_OVERRIDES["docking2d"], **{"evaluation.actions": "sampled"}
    )
    result = train(
        RunSpec(
            env="docking2d",
            algo="ppo",
            rta="explicit_simplex",
            config="baseline",
            seed=2,
            out_dir=tmp_path,
            overrides=overrides,
        )
    )
    for name in ("train_eval.csv", "final_eval.csv"):
        header, *lines = (result.run_dir / name).read_text().splitlines()
        column = header.split(",").index(ACTIONS_COLUMN)
        assert {line.split(",")[column] for line in lines} == {SAMPLED_ACTIONS}


@pytest.mark.parametrize("raw_actions", [False, True], ids=["predict", "raw"])
@pytest.mark.parametrize(
    ("env", "algo"),
    [("docking2d", "sac"), ("docking3d", "sac"), ("docking2d", "ppo"), ("pendulum", "ppo")],
)
def test_rows_through_the_batch_1_kernels_draw_what_sb3s_modules_give(
    env: str, algo: str, raw_actions: bool
) -> None:
    # The lean per-row path (`sb3_hooks.gaussian_rows`, the draws' arithmetic over all rows
    # at once) against SB3's modules called on each row alone, over 300 observations with
    # each row's own generator: bitwise.
    config = _config(env, algo, "none", {"max_steps": 5})
    model = _bold_policy(config)
    lean = _SampledActions(model, raw_actions)
    modules = _SampledActions(model, raw_actions)
    modules.rows = None
    assert lean.rows is not None
    shape = model.observation_space.shape
    assert shape is not None
    obs = np.random.default_rng(3).normal(size=(300, *shape)).astype(np.float32)
    got = lean(list(obs), [action_noise(i) for i in range(300)])
    expected = np.stack([modules([o], [action_noise(i)])[0] for i, o in enumerate(obs)])
    assert got.dtype == expected.dtype
    assert got.tobytes() == expected.tobytes()
    # The draws matter: other generators give other actions.
    other = lean(list(obs), [action_noise(i + 1) for i in range(300)])
    assert other.tobytes() != got.tobytes()
