"""Helpers for the training tests: a test-only filter, tiny overrides, buffer recorders."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback, CallbackList

import rta_ablation  # noqa: F401  (registers the envs)
from rta_ablation import rta
from rta_ablation.rta.base import RTAResult
from rta_ablation.training import Learner, RunSpec, build_learner, resolve_config

CLIP = "clip_test"
"""A test-only filter: clips the action to 30 % of its bounds; intervened when it clipped."""


class ClipFilter:
    """Clip to a fraction of the action box; report an intervention when it changed u."""

    name = CLIP

    def __init__(self, env: Any, profile: str, fraction: float = 0.3) -> None:
        self.low = fraction * env.dynamics.action_low
        self.high = fraction * env.dynamics.action_high

    def filter(self, state: np.ndarray, u_desired: np.ndarray) -> RTAResult:
        u = np.clip(u_desired, self.low, self.high)
        return RTAResult(u_actual=u, intervened=bool(np.any(u != u_desired)), backup_used=False)

    def reset(self) -> None:
        pass

    def backup(self, state: np.ndarray) -> np.ndarray:
        return np.zeros_like(self.high)


rta.register(CLIP, ClipFilter, overwrite=True)

COUNTING = "counting_test"
"""A test-only filter with memory: ClipFilter's action shrunk by 10⁻⁶ per call it has made
so far, never reset, so an episode's rows depend on the episodes the instance played."""


class CountingFilter(ClipFilter):
    """ClipFilter, its action scaled by 1 − 10⁻⁶ · (calls so far); `reset` keeps the count."""

    name = COUNTING

    def __init__(self, env: Any, profile: str) -> None:
        super().__init__(env, profile)
        self.calls = 0

    def filter(self, state: np.ndarray, u_desired: np.ndarray) -> RTAResult:
        self.calls += 1
        result = super().filter(state, u_desired)
        return result._replace(u_actual=result.u_actual * (1.0 - 1e-6 * self.calls))


rta.register(COUNTING, CountingFilter, overwrite=True)

# Speed limit ≈ 0.01 + 1e-4·d_H m/s: random thrust breaks it within a few steps.
TIGHT_DOCKING = {"max_steps": 30, "docking_speed": 0.01, "speed_limit_slope": 0.0001}


def ppo_overrides(n_steps: int = 64, **extra: Any) -> dict[str, Any]:
    """A tiny PPO run: one rollout of `n_steps`, small networks, tiny evaluations."""
    return {
        "total_timesteps": n_steps,
        "ppo.n_steps": n_steps,
        "ppo.n_epochs": 2,
        "ppo.net_arch_pi": [8],
        "ppo.net_arch_vf": [8],
        "evaluation.every": n_steps,
        "evaluation.episodes": 2,
        "evaluation.final_episodes": 2,
        **extra,
    }


def sac_overrides(steps: int = 60, **extra: Any) -> dict[str, Any]:
    """A tiny SAC run that only collects (learning starts after the budget)."""
    return {
        "total_timesteps": steps,
        "sac.net_arch": [8],
        "sac.batch_size": 8,
        "sac.learning_starts": steps + 1,
        "evaluation.every": steps,
        "evaluation.episodes": 2,
        "evaluation.final_episodes": 2,
        **extra,
    }


def tiny_spec(tmp_path: Path, **kwargs: Any) -> RunSpec:
    """A RunSpec writing under `tmp_path`."""
    kwargs.setdefault("out_dir", tmp_path)
    return RunSpec(**kwargs)


@dataclass
class Recorded:
    """What a Recorder saw: the step infos and, for PPO, the rollout buffer before training."""

    infos: list[dict[str, Any]] = field(default_factory=list)
    buffer: dict[str, np.ndarray] = field(default_factory=dict)


class Recorder(BaseCallback):
    """Copy each step's info; at the first PPO rollout end, snapshot the buffer and what the
    (still unchanged) policy says about the stored observations and actions."""

    def __init__(self, out: Recorded) -> None:
        super().__init__()
        self.out = out

    def _on_step(self) -> bool:
        info = self.locals["infos"][0]
        self.out.infos.append(
            {
                "components": dict(info["reward_components"]),
                "rta": dict(info["rta"]) if "rta" in info else None,
                "truncated": bool(info["TimeLimit.truncated"]),
                "done": bool(self.locals["dones"][0]),
                "terminal_obs": info.get("terminal_observation"),
            }
        )
        return True

    def _on_rollout_end(self) -> None:
        buffer = getattr(self.model, "rollout_buffer", None)
        if buffer is None or self.out.buffer:
            return
        obs = th.as_tensor(buffer.observations[:, 0])
        actions = th.as_tensor(buffer.actions[:, 0])
        with th.no_grad():
            values, log_prob, _ = self.model.policy.evaluate_actions(obs, actions)
            terminal_values = [
                float(self.model.policy.predict_values(th.as_tensor(i["terminal_obs"][None]))[0, 0])
                if i["truncated"]
                else 0.0
                for i in self.out.infos
            ]
        self.out.buffer = {
            "rewards": buffer.rewards[:, 0].copy(),
            "actions": buffer.actions[:, 0].copy(),
            "log_probs": buffer.log_probs[:, 0].copy(),
            "values": buffer.values[:, 0].copy(),
            "policy_log_probs": log_prob.numpy().copy(),
            "policy_values": values[:, 0].numpy().copy(),
            "terminal_values": np.array(terminal_values),
        }


def collect(tmp_path: Path, **spec: Any) -> tuple[Learner, Recorded]:
    """Resolve a spec, train it for its budget with a Recorder, return both."""
    config, _ = resolve_config(tiny_spec(tmp_path, **spec))
    learner = build_learner(config)
    recorded = Recorded()
    learner.model.learn(
        config.total_timesteps, callback=CallbackList([learner.rewriter, Recorder(recorded)])
    )
    return learner, recorded
