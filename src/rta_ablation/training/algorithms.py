"""Build and load the SB3 model of a run from its config (PPO or SAC, sb3 or spinup)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch as th
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecEnv
from torch import nn

from rta_ablation.training.config import PPOConfig, RunConfig, SACConfig, check_algo
from rta_ablation.training.configurations import Configuration, get_configuration
from rta_ablation.training.fast_paths import FAST, FastPaths
from rta_ablation.training.lean_sac import LeanSAC, LeanStartStepsSAC
from rta_ablation.training.sb3_hooks import (
    EstimatedTransitionReplayBuffer,
    SpinupPPO,
    StartStepsSAC,
    install_lean_forward,
)

_ACTIVATIONS: dict[str, type[nn.Module]] = {"tanh": nn.Tanh, "relu": nn.ReLU}


def model_class(config: RunConfig, paths: FastPaths = FAST) -> type[BaseAlgorithm]:
    """The SB3 class that trains (and loads) the run's model."""
    check_algo(config.algo)
    if config.algo == "ppo":
        assert config.ppo is not None
        return SpinupPPO if config.ppo.style == "spinup" else PPO
    assert config.sac is not None
    if paths.lean_sac_update:
        return LeanSAC if config.sac.start_steps is None else LeanStartStepsSAC
    return SAC if config.sac.start_steps is None else StartStepsSAC


def _ppo_kwargs(p: PPOConfig, n_envs: int) -> dict[str, Any]:
    full_batch = p.n_steps * n_envs
    kwargs: dict[str, Any] = {
        "learning_rate": p.learning_rate,
        "n_steps": p.n_steps,
        "batch_size": full_batch if p.batch_size is None else p.batch_size,
        "n_epochs": p.n_epochs,
        "gamma": p.gamma,
        "gae_lambda": p.gae_lambda,
        "clip_range": p.clip_range,
        "normalize_advantage": p.normalize_advantage,
        "ent_coef": p.ent_coef,
        "vf_coef": p.vf_coef,
        "max_grad_norm": float("inf") if p.max_grad_norm is None else p.max_grad_norm,
        "target_kl": p.target_kl,
        "policy_kwargs": {
            "net_arch": {"pi": list(p.net_arch_pi), "vf": list(p.net_arch_vf)},
            "activation_fn": _ACTIVATIONS[p.activation],
            "log_std_init": p.log_std_init,
            "ortho_init": p.ortho_init,
        },
    }
    if p.style == "spinup":
        kwargs["critic_learning_rate"] = p.critic_lr
    return kwargs


def _sac_kwargs(s: SACConfig) -> dict[str, Any]:
    kwargs: dict[str, Any] = {
        "learning_rate": s.learning_rate,
        "buffer_size": s.buffer_size,
        "learning_starts": s.learning_starts,
        "batch_size": s.batch_size,
        "tau": s.tau,
        "gamma": s.gamma,
        "ent_coef": s.ent_coef,
        "train_freq": s.train_freq,
        "gradient_steps": s.gradient_steps,
        "policy_kwargs": {
            "net_arch": list(s.net_arch),
            "activation_fn": _ACTIVATIONS[s.activation],
        },
    }
    if s.start_steps is not None:
        kwargs["start_steps"] = s.start_steps
    return kwargs


VALIDATE_DISTRIBUTIONS = False
"""torch.distributions' argument checks, set process-wide when a model is built or loaded.
They only check values (never change them) and cost about a quarter of a small policy's
forward pass, which is most of a rollout step; a test checks identical runs either way."""


def _set_distribution_checks() -> None:
    th.distributions.Distribution.set_default_validate_args(VALIDATE_DISTRIBUTIONS)


def build_model(
    config: RunConfig,
    env: VecEnv,
    configuration: Configuration | None = None,
    paths: FastPaths = FAST,
) -> BaseAlgorithm:
    """A fresh model for the run, seeded with the run's seed, on the CPU.

    Args:
        config: the run.
        env: its training env, vectorised.
        configuration: the run's configuration when the caller has it (a resolved run);
            None looks it up by name.
        paths: the fast paths to build with (see `FastPaths`).
    """
    _set_distribution_checks()
    cls = model_class(config, paths)
    if config.algo == "ppo":
        assert config.ppo is not None
        kwargs = _ppo_kwargs(config.ppo, env.num_envs)
    else:
        assert config.sac is not None
        kwargs = _sac_kwargs(config.sac)
        if (configuration or get_configuration(config.configuration)).estimated_transitions:
            kwargs["replay_buffer_class"] = EstimatedTransitionReplayBuffer
    model = cls("MlpPolicy", env, seed=config.seed, device="cpu", verbose=0, **kwargs)
    if config.algo == "ppo" and paths.lean_forward:
        install_lean_forward(model.policy)
    return model


def load_model(config: RunConfig, path: Path) -> BaseAlgorithm:
    """Load a saved model of the run (for evaluation) on the CPU."""
    _set_distribution_checks()
    return model_class(config).load(path, device="cpu")
