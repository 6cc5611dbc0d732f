"""The lean SAC update trains exactly as SB3's SAC: parameters, optimizer state, buffer."""

# SB3 samples with numpy's legacy global generator, which these tests seed.
# ruff: noqa: NPY002

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.logger import Logger

from rta_ablation.training import RunSpec, algorithms, build_learner, resolve_config
from rta_ablation.training.lean_sac import LeanSAC, lean_update_eligible, sample_batches
from rta_ablation.training.sb3_hooks import StartStepsSAC
from tests.training.helpers import CLIP

_SHORT = {"total_timesteps": 300, "sac.learning_starts": 50, "evaluation.every": 300}


def _trained(monkeypatch: pytest.MonkeyPatch, lean: bool, **spec: Any) -> Any:
    config, _ = resolve_config(RunSpec(algo="sac", seed=5, **spec))
    learner = build_learner(config, algorithms.FastPaths(lean_sac_update=lean))
    model = learner.model
    assert isinstance(model, LeanSAC) is lean
    if not lean:
        assert type(model) in (SAC, StartStepsSAC)  # stock SB3 training
    model.learn(config.total_timesteps, callback=learner.rewriter)
    return model


def _state(model: Any) -> dict[str, th.Tensor]:
    """Every tensor training changes: parameters, optimizer moments and steps, α."""
    state = {f"policy.{k}": v for k, v in model.policy.state_dict().items()}
    for name in ("actor", "critic"):
        optimizer = getattr(model, name).optimizer
        for i, entry in optimizer.state_dict()["state"].items():
            for key, value in entry.items():
                state[f"{name}.optimizer.{i}.{key}"] = value
    if model.ent_coef_optimizer is not None:
        state["log_ent_coef"] = model.log_ent_coef
    return state


def _assert_same_training(sb3: Any, lean: Any) -> None:
    expected, got = _state(sb3), _state(lean)
    assert expected.keys() == got.keys()
    differences = {k: float((expected[k] - got[k]).abs().max().detach()) for k in expected}
    assert max(differences.values()) == 0.0, differences
    for name in ("observations", "next_observations", "actions", "rewards", "dones"):
        np.testing.assert_array_equal(
            getattr(sb3.replay_buffer, name), getattr(lean.replay_buffer, name)
        )
    assert sb3._n_updates == lean._n_updates > 0
    for key in ("train/actor_loss", "train/critic_loss", "train/ent_coef"):
        assert sb3.logger.name_to_value.get(key) == lean.logger.name_to_value.get(key)
    # Evaluation (deterministic) and rollout (sampled) actions, and the random draws taken.
    shape = sb3.observation_space.shape
    obs = np.random.default_rng(1).normal(size=(5, *shape)).astype(np.float32)
    for deterministic in (True, False):
        actions = []
        for model in (sb3, lean):
            th.manual_seed(3)
            actions.append((model.predict(obs, deterministic=deterministic)[0], th.randn(1)))
        np.testing.assert_array_equal(actions[0][0], actions[1][0])
        assert th.equal(actions[0][1], actions[1][1])


_TINY = {
    "total_timesteps": 120,
    "sac.learning_starts": 20,
    "evaluation.every": 120,
    "sac.net_arch": [16, 16],
    "sac.batch_size": 32,
}


@pytest.mark.parametrize(
    "spec",
    [
        # A preset as it is (64-64 networks, batches of 256).
        {"env": "docking2d", "preset": "sb3", "overrides": {**_SHORT, "total_timesteps": 120}},
        {"env": "docking2d", "preset": "spinup", "overrides": {**_TINY, "sac.start_steps": 40}},
        {"env": "pendulum", "preset": "sb3", "overrides": _TINY},
        # A filter in training with corrected actions and punishments rewriting the buffer.
        {"env": "docking2d", "rta": CLIP, "config": "rta_corrected_action", "overrides": _TINY},
        {"env": "docking2d", "rta": CLIP, "config": "rta_punishment", "overrides": _TINY},
        # Two buffer rows on intervening steps (nsa's estimated transitions).
        {"env": "pendulum", "rta": "implicit_simplex", "config": "nsa", "overrides": _TINY},
        # A learnt α, several gradient steps per phase, a tanh network, docking3d.
        {
            "env": "docking3d",
            "overrides": {
                **_TINY,
                "sac.ent_coef": "auto",
                "sac.train_freq": 4,
                "sac.gradient_steps": 3,
                "sac.activation": "tanh",
            },
        },
        # The presets as they are over 300 steps.
        pytest.param(
            {
                "env": "docking2d",
                "preset": "spinup",
                "overrides": {**_SHORT, "sac.start_steps": 100},
            },
            marks=pytest.mark.slow,
        ),
        pytest.param(
            {"env": "pendulum", "preset": "sb3", "overrides": _SHORT}, marks=pytest.mark.slow
        ),
        pytest.param(
            {"env": "docking3d", "preset": "sb3", "overrides": _SHORT}, marks=pytest.mark.slow
        ),
    ],
    ids=[
        "docking2d-sb3",
        "docking2d-spinup",
        "pendulum-sb3",
        "corrected",
        "punished",
        "nsa",
        "auto",
        "docking2d-spinup-preset",
        "pendulum-sb3-preset",
        "docking3d-sb3-preset",
    ],
)
def test_lean_update_trains_exactly_as_sb3(monkeypatch: pytest.MonkeyPatch, spec) -> None:
    sb3 = _trained(monkeypatch, False, **spec)
    lean = _trained(monkeypatch, True, **spec)
    _assert_same_training(sb3, lean)


def test_lean_update_after_loading_matches_sb3(tmp_path: Path, monkeypatch) -> None:
    # A saved lean model loads into stock SAC with the same tensors; training both from the
    # loaded files (optimizer state included) stays identical.
    spec = {"env": "pendulum", "preset": "sb3", "overrides": _TINY}
    trained = _trained(monkeypatch, True, **spec)
    trained.save(tmp_path / "model.zip")
    trained.save_replay_buffer(tmp_path / "buffer.pkl")
    models = []
    for cls in (SAC, LeanSAC):
        model = cls.load(tmp_path / "model.zip", device="cpu")
        model.load_replay_buffer(tmp_path / "buffer.pkl")
        model.set_logger(Logger(None, []))
        models.append(model)
    sb3, lean = models
    assert all(th.equal(v, _state(trained)[k]) for k, v in _state(sb3).items())
    for model in (sb3, lean):
        np.random.seed(0)
        th.manual_seed(0)
        model.train(gradient_steps=7, batch_size=64)
    _assert_same_training(sb3, lean)


def test_sample_batches_draws_what_the_buffer_would() -> None:
    space = gym.spaces.Box(-1.0, 1.0, (3,), dtype=np.float32)
    for n_envs in (1, 2):
        buffer = ReplayBuffer(50, space, space, n_envs=n_envs)
        rng = np.random.default_rng(0)
        for t in range(30):
            obs = rng.normal(size=(n_envs, 3)).astype(np.float32)
            buffer.add(obs, obs + 1, obs / 2, rng.normal(size=n_envs), t % 7 == 0, [{}] * n_envs)
        np.random.seed(1)
        expected = [buffer.sample(8) for _ in range(4)]
        next_draw = np.random.randint(1 << 30)
        np.random.seed(1)
        got = sample_batches(buffer, 4, 8, gamma=0.9)
        assert np.random.randint(1 << 30) == next_draw  # the same numbers were consumed
        for step, sample in enumerate(expected):
            assert th.equal(got.observations[step], sample.observations)
            assert th.equal(got.actions[step], sample.actions)
            assert th.equal(got.next_observations[step], sample.next_observations)
            assert th.equal(got.rewards[step], sample.rewards)
            assert th.equal(got.discounts[step], (1 - sample.dones) * 0.9)


def test_models_the_lean_update_does_not_cover_train_with_sb3() -> None:
    env = gym.make("Pendulum-v1")
    assert lean_update_eligible(LeanSAC("MlpPolicy", env, policy_kwargs={"net_arch": [8]}))
    for kwargs in (
        {"use_sde": True},
        {"policy_kwargs": {"net_arch": [8], "optimizer_kwargs": {"amsgrad": True}}},
        {
            "optimize_memory_usage": True,
            "replay_buffer_kwargs": {"handle_timeout_termination": False},
        },
    ):
        model = LeanSAC("MlpPolicy", env, learning_starts=10, batch_size=8, **kwargs)
        assert not lean_update_eligible(model)
        model.learn(20)
        assert model._n_updates == 10 and model._lean_networks is None


def test_a_deep_copy_of_a_lean_policy_rolls_out_with_its_own_parameters() -> None:
    import copy

    config, _ = resolve_config(RunSpec(env="docking2d", algo="sac", seed=5, overrides=_TINY))
    model = build_learner(config).model
    assert isinstance(model, LeanSAC) and "forward" in vars(model.policy.actor)
    twin = copy.deepcopy(model.policy)
    with th.no_grad():
        for parameter in twin.parameters():
            parameter.mul_(1.5)
    obs = np.random.default_rng(2).normal(size=(3, 4)).astype(np.float32)
    for deterministic in (True, False):
        actions = []
        for policy, forward in (
            (model.policy, None),
            (twin, None),
            (twin, type(twin.actor).forward.__get__(twin.actor)),  # SB3's own pass of the copy
        ):
            th.manual_seed(3)
            with th.no_grad():
                tensor = th.as_tensor(obs)
                actions.append((forward or policy.actor)(tensor, deterministic=deterministic))
        assert not th.equal(actions[0], actions[1])
        assert th.equal(actions[1], actions[2])
    # The mode switch is the copy's own too.
    model.policy.set_training_mode(False)
    twin.set_training_mode(True)
    assert twin.training and twin.actor.training and not model.policy.training
