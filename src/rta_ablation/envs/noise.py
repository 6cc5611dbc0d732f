"""Evaluation under noise: seeded observation and actuation noise, perturbed plant parameters."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from rta_ablation.envs.interface import InvalidParameterError

OBSERVATION_STREAM = 0
ACTION_STREAM = 1
"""Indices of the two noise streams in an episode's seed sequence."""


class NoisyEnv(gym.Wrapper[Any, Any, Any, Any]):
    """Add zero-mean Gaussian noise to what the agent observes and to what the env executes.

    Observation noise models the sensors of the agent: it is added to the observation of
    `reset` and of every `step`, in observation units, and not clipped to the observation
    space. The env's `state`, which the RTA filters read, stays exact.

    Actuation noise models the actuator: it is added to the action passed to `step`, in
    action units, before the env clips it to its bounds. Under an `RTAWrapper` (which wraps
    this env) that action is the filter's `u_actual`, so the filter never sees the noise.

    Each `reset(seed=s)` restarts both noise streams from the sequence (seed, s, stream), so
    an episode's noise depends on its reset seed and the noise seed alone: the same
    episode gets the same noise played alone or beside others, and two levels of one kind
    scale the same standard normal draws (paired comparisons across levels).

    Args:
        env: the plant.
        obs_std: standard deviation per observation component (observation units).
        action_std: standard deviation per action component (action units).
        seed: the noise seed (a non-negative integer).
    """

    def __init__(
        self, env: gym.Env[Any, Any], obs_std: np.ndarray, action_std: np.ndarray, seed: int
    ) -> None:
        super().__init__(env)
        self.obs_std = noise_stds("obs_std", obs_std, env.observation_space.shape)
        self.action_std = noise_stds("action_std", action_std, env.action_space.shape)
        self.seed = seed
        self._noisy_obs = bool(np.any(self.obs_std > 0.0))
        self._noisy_action = bool(np.any(self.action_std > 0.0))
        self._streams = self._generators(None)

    def _generators(self, episode_seed: int | None) -> tuple[np.random.Generator, ...]:
        head = [self.seed] if episode_seed is None else [self.seed, episode_seed]
        return tuple(
            np.random.default_rng([*head, stream]) for stream in (OBSERVATION_STREAM, ACTION_STREAM)
        )

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        if seed is not None:
            self._streams = self._generators(seed)
        obs, info = self.env.reset(seed=seed, options=options)
        return self._observe(obs), info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        if self._noisy_action:
            noise = self._streams[ACTION_STREAM].standard_normal(self.action_std.shape)
            action = np.asarray(action, dtype=np.float64) + self.action_std * noise
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._observe(obs), float(reward), terminated, truncated, info

    def _observe(self, obs: Any) -> Any:
        if not self._noisy_obs:
            return obs
        arr = np.asarray(obs)
        noise = self._streams[OBSERVATION_STREAM].standard_normal(self.obs_std.shape)
        return (arr + self.obs_std * noise).astype(arr.dtype)


def noise_stds(name: str, value: Any, shape: tuple[int, ...] | None) -> np.ndarray:
    """`value` (one number, or one per component) as finite non-negative standard
    deviations of `shape`.

    Raises:
        InvalidParameterError: a wrong count of components, or a negative or non-finite one.
    """
    shape = shape or ()
    arr = np.asarray(value, dtype=np.float64)
    size = int(np.prod(shape))
    if arr.ndim == 0:
        arr = np.full(shape, float(arr))
    elif arr.size == size:
        arr = arr.reshape(shape)
    else:
        raise InvalidParameterError(
            f"{name} must be one number or {size} (one per component), got {arr.size}"
        )
    if not (np.all(np.isfinite(arr)) and np.all(arr >= 0.0)):
        raise InvalidParameterError(f"{name} must be finite and >= 0, got {arr.tolist()}")
    return arr


def dynamics_fields(params: object) -> tuple[str, ...]:
    """The parameters of an env's parameter dataclass that a perturbation may scale: its
    class attribute `DYNAMICS_FIELDS` (none when the class declares none)."""
    return tuple(getattr(type(params), "DYNAMICS_FIELDS", ()))


def perturbation(params: object, factors: Mapping[str, float]) -> dict[str, Any]:
    """The parameter changes that build a perturbed plant: each named dynamics parameter
    times its factor, and the task's fields that depend on them pinned to their nominal
    values (the params' `nominal_task_fields()`, when it has one), so a perturbed plant
    changes the physics and never the task it is scored on.

    Args:
        params: the env's nominal parameter dataclass.
        factors: dynamics parameter → positive factor on its nominal value.

    Raises:
        InvalidParameterError: params that are no dataclass, a parameter that is not a
            declared dynamics parameter (naming the valid ones), or a bad factor.
    """
    if not factors:
        return {}
    valid = dynamics_fields(params)
    kind = type(params).__name__
    if not (dataclasses.is_dataclass(params) and valid):
        raise InvalidParameterError(
            f"{kind} declares no dynamics parameters to perturb (a DYNAMICS_FIELDS class "
            "attribute on the env's parameter dataclass)"
        )
    unknown = sorted(set(factors) - set(valid))
    if unknown:
        raise InvalidParameterError(
            f"unknown dynamics parameter(s) {unknown} of {kind} to perturb; valid: {list(valid)}"
        )
    for name, factor in factors.items():
        if not _positive_number(factor):
            raise InvalidParameterError(
                f"the factor of {name} must be a finite number > 0, got {factor!r}"
            )
    pinned = getattr(params, "nominal_task_fields", None)
    changes = dict(pinned()) if callable(pinned) else {}
    changes.update({name: getattr(params, name) * float(f) for name, f in factors.items()})
    return changes


def _positive_number(value: object) -> bool:
    return (
        isinstance(value, (int, float))
        and not isinstance(value, bool)
        and math.isfinite(value)
        and value > 0.0
    )
