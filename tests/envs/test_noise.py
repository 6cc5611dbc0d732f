"""Noise wrapper and plant perturbations: the noise is the seeded draws, the task stays."""

from __future__ import annotations

import numpy as np
import pytest

from rta_ablation.envs import DockingEnv, DockingParams, InvalidParameterError, PendulumEnv
from rta_ablation.envs.noise import (
    ACTION_STREAM,
    OBSERVATION_STREAM,
    NoisyEnv,
    dynamics_fields,
    perturbation,
)


def _draws(seed: int, episode_seed: int, stream: int, n: int, size: int) -> np.ndarray:
    rng = np.random.default_rng([seed, episode_seed, stream])
    return np.array([rng.standard_normal(size) for _ in range(n)])


def test_observations_get_the_seeded_noise_and_the_state_stays_exact() -> None:
    std = np.array([0.01, 0.02, 0.5])
    noisy = NoisyEnv(PendulumEnv(), std, np.zeros(1), seed=7)
    plain = PendulumEnv()
    z = _draws(7, 42, OBSERVATION_STREAM, 4, 3)
    obs, _ = noisy.reset(seed=42)
    expected, _ = plain.reset(seed=42)
    np.testing.assert_array_equal(obs, (expected + std * z[0]).astype(np.float32))
    for k in range(1, 4):
        obs, *_ = noisy.step(np.array([1.0]))
        expected, *_ = plain.step(np.array([1.0]))
        np.testing.assert_array_equal(obs, (expected + std * z[k]).astype(np.float32))
        np.testing.assert_array_equal(noisy.unwrapped.state, plain.state)  # type: ignore[attr-defined]
    assert obs.dtype == np.float32


def test_actuation_noise_is_added_to_the_executed_action_before_the_clip() -> None:
    noisy = NoisyEnv(PendulumEnv(), np.zeros(3), np.array([2.0]), seed=1)
    plain = PendulumEnv()
    noisy.reset(seed=5)
    plain.reset(seed=5)
    z = _draws(1, 5, ACTION_STREAM, 3, 1)
    for k in range(3):
        obs, *_ = noisy.step(np.array([14.0]))
        expected, *_ = plain.step(np.clip(np.array([14.0]) + 2.0 * z[k], -15.0, 15.0))
        np.testing.assert_array_equal(obs, expected)


def test_an_episode_noise_depends_on_its_seeds_alone() -> None:
    def episode(env: NoisyEnv, seed: int) -> list[np.ndarray]:
        out = [env.reset(seed=seed)[0]]
        out += [env.step(np.array([0.5]))[0] for _ in range(5)]
        return out

    env = NoisyEnv(PendulumEnv(), np.full(3, 0.1), np.array([1.0]), seed=3)
    first = episode(env, 10)
    episode(env, 11)  # another episode in between changes nothing
    np.testing.assert_array_equal(first, episode(env, 10))
    other = NoisyEnv(PendulumEnv(), np.full(3, 0.1), np.array([1.0]), seed=4)
    assert not np.array_equal(first, episode(other, 10))


def test_zero_noise_passes_everything_through() -> None:
    noisy = NoisyEnv(PendulumEnv(), np.zeros(3), np.zeros(1), seed=0)
    plain = PendulumEnv()
    np.testing.assert_array_equal(noisy.reset(seed=2)[0], plain.reset(seed=2)[0])
    np.testing.assert_array_equal(noisy.step(np.array([3.0]))[0], plain.step(np.array([3.0]))[0])


@pytest.mark.parametrize(
    ("std", "match"),
    [
        ([0.1, 0.2], "one number or 3"),
        (-0.1, "finite and >= 0"),
        (float("nan"), "finite and >= 0"),
    ],
)
def test_bad_standard_deviations_are_refused(std: object, match: str) -> None:
    with pytest.raises(InvalidParameterError, match=match):
        NoisyEnv(PendulumEnv(), std, np.zeros(1), seed=0)  # type: ignore[arg-type]


def test_perturbation_scales_the_named_dynamics_parameters() -> None:
    params = PendulumEnv().params
    assert dynamics_fields(params) == ("g", "length", "mass")
    assert perturbation(params, {"mass": 1.5, "length": 0.8}) == {"mass": 1.5, "length": 0.8}
    plant = PendulumEnv(**perturbation(params, {"mass": 2.0}))
    assert plant.params.mass == 2.0 and plant.dynamics.params.mass == 2.0


def test_docking_perturbation_keeps_the_nominal_task() -> None:
    params = DockingParams()
    changes = perturbation(params, {"mean_motion": 2.0, "mass": 0.5})
    assert changes == {
        "speed_limit_slope": 2.0 * params.mean_motion,
        "mean_motion": 2.0 * params.mean_motion,
        "mass": 6.0,
    }
    plant, nominal = DockingEnv(**changes), DockingEnv()
    assert plant.params.slope == nominal.params.slope
    state = np.array([100.0, 50.0, 0.1, -0.2])
    assert [c(state) for c in plant.constraints] == [c(state) for c in nominal.constraints]
    assert not np.array_equal(plant.dynamics.b, nominal.dynamics.b)


@pytest.mark.parametrize(
    ("factors", "match"),
    [
        ({"theta_limit": 1.1}, r"unknown dynamics parameter\(s\) \['theta_limit'\].*'g', 'length'"),
        ({"mass": 0.0}, "factor of mass must be a finite number > 0"),
        ({"mass": True}, "factor of mass"),
    ],
)
def test_bad_perturbations_name_the_valid_choices(factors: dict, match: str) -> None:
    with pytest.raises(InvalidParameterError, match=match):
        perturbation(PendulumEnv().params, factors)
