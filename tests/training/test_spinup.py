"""The `spinup` flavour keeps Spinning Up's semantics where they differ from SB3's."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO, SAC

from rta_ablation.training import build_learner, resolve_config
from rta_ablation.training.sb3_hooks import RewardToGoRolloutBuffer, SpinupPPO, StartStepsSAC
from tests.training.helpers import ppo_overrides, sac_overrides, tiny_spec


def _buffer(gamma: float) -> RewardToGoRolloutBuffer:
    obs = gym.spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
    act = gym.spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
    buffer = RewardToGoRolloutBuffer(4, obs, act, device="cpu", gamma=gamma, gae_lambda=1.0)
    for reward, start in zip([1.0, 2.0, 3.0, 4.0], [1.0, 0.0, 1.0, 0.0], strict=True):
        buffer.add(
            np.zeros((1, 1), np.float32),
            np.zeros((1, 1), np.float32),
            np.array([reward]),
            np.array([start]),
            th.zeros(1, 1),
            th.zeros(1),
        )
    return buffer


@pytest.mark.parametrize(
    ("last_done", "expected"),
    [
        # Episode [1, 2] ends at step 1; episode [3, 4] is cut by the rollout, bootstrap V = 10.
        (False, [1 + 0.5 * 2, 2, 3 + 0.5 * 9, 4 + 0.5 * 10]),
        (True, [1 + 0.5 * 2, 2, 3 + 0.5 * 4, 4]),
    ],
)
def test_reward_to_go_targets(last_done: bool, expected: list[float]) -> None:
    buffer = _buffer(gamma=0.5)
    buffer.compute_returns_and_advantage(th.tensor([[10.0]]), np.array([last_done]))
    np.testing.assert_array_equal(buffer.returns[:, 0], np.array(expected, dtype=np.float32))


def _adam_steps(optimizer: th.optim.Optimizer) -> set[int]:
    return {int(state["step"]) for state in optimizer.state.values()}


def test_spinup_ppo_critic_keeps_training_after_the_kl_stop(tmp_path: Path) -> None:
    config, _ = resolve_config(
        tiny_spec(
            tmp_path,
            env="pendulum",
            algo="ppo",
            preset="spinup",
            overrides=ppo_overrides(**{"ppo.n_epochs": 5, "ppo.target_kl": 1e-9}),
        )
    )
    model = build_learner(config).model
    assert isinstance(model, SpinupPPO)
    model.learn(config.total_timesteps)
    # The first actor step happens at KL 0; the next check exceeds 1.5 × target_kl.
    assert _adam_steps(model.actor_optimizer) == {1}
    assert _adam_steps(model.critic_optimizer) == {5}


def test_spinup_ppo_uses_separate_learning_rates(tmp_path: Path) -> None:
    config, _ = resolve_config(tiny_spec(tmp_path, env="pendulum", algo="ppo", preset="spinup"))
    model = build_learner(config).model
    assert isinstance(model, SpinupPPO)
    assert [g["lr"] for g in model.actor_optimizer.param_groups] == [3e-4]
    assert [g["lr"] for g in model.critic_optimizer.param_groups] == [1e-3]
    assert model.policy.log_std.detach().numpy().tolist() == [-0.5]
    assert isinstance(model.rollout_buffer, RewardToGoRolloutBuffer)


def test_sb3_ppo_preset_is_plain_sb3(tmp_path: Path) -> None:
    config, _ = resolve_config(tiny_spec(tmp_path, env="docking2d", algo="ppo", preset="sb3"))
    model = build_learner(config).model
    assert type(model) is PPO
    assert model.batch_size == model.n_steps == 10564
    assert model.learning_rate == 0.001344


@pytest.mark.parametrize(("start_steps", "random_steps"), [(30, 30), (None, 5)])
def test_sac_start_steps_are_separate_from_learning_starts(
    tmp_path: Path, start_steps: int | None, random_steps: int
) -> None:
    overrides = sac_overrides(40, **{"sac.learning_starts": 5, "sac.start_steps": start_steps})
    config, _ = resolve_config(
        tiny_spec(tmp_path, env="pendulum", algo="sac", preset="spinup", overrides=overrides)
    )
    model = build_learner(config).model
    assert isinstance(model, SAC)
    assert isinstance(model, StartStepsSAC) == (start_steps is not None)
    space = model.action_space
    calls = []
    original = space.sample

    def counting_sample(*args: object, **kwargs: object) -> np.ndarray:
        calls.append(model.num_timesteps)
        return original(*args, **kwargs)

    space.sample = counting_sample  # type: ignore[method-assign]
    model.learn(40)
    assert calls == list(range(random_steps))


def test_sac_updates_start_after_learning_starts(tmp_path: Path) -> None:
    overrides = sac_overrides(
        40,
        **{
            "sac.learning_starts": 5,
            "sac.start_steps": 30,
            "sac.train_freq": 1,
            "sac.gradient_steps": 1,
        },
    )
    config, _ = resolve_config(
        tiny_spec(tmp_path, env="pendulum", algo="sac", preset="spinup", overrides=overrides)
    )
    model = build_learner(config).model
    model.learn(40)
    assert model._n_updates == 35  # one per step from t = 6 to 40
