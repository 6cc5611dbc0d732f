"""The optional observation scaling wrapper."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from rta_ablation import rta
from rta_ablation.envs import InvalidParameterError, ScaleObservation, docking_scale, make_env


def test_observations_are_divided_by_the_scale_and_the_state_is_untouched() -> None:
    env = ScaleObservation(make_env("docking2d"), docking_scale(2))
    obs, _ = env.reset(seed=0, options={"state": [120.0, -50.0, 0.25, 0.0]})
    np.testing.assert_allclose(obs, [1.2, -0.5, 0.5, 0.0], rtol=1e-6)
    np.testing.assert_array_equal(env.unwrapped.state, [120.0, -50.0, 0.25, 0.0])
    assert env.observation_space.contains(obs)


def test_the_rta_filters_on_the_true_state_under_scaling() -> None:
    base = make_env("docking2d")
    env = rta.RTAWrapper(
        ScaleObservation(base, docking_scale(2)), rta.make("explicit_simplex", base)
    )
    env.reset(seed=0, options={"state": [100.0, 0.0, -0.4, 0.0]})
    _, _, _, _, info = env.step(np.array([-1.0, 0.0]))
    assert info["rta"]["intervened"]


def test_scaled_env_passes_the_checker() -> None:
    env = ScaleObservation(make_env("docking3d"), docking_scale(3))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
        env.reset(seed=1)
        env.step(env.action_space.sample())


@pytest.mark.parametrize("scale", [[1.0, 1.0, 1.0], [1.0, 0.0, 1.0, 1.0], [1, 1, np.nan, 1]])
def test_bad_scales_are_named(scale) -> None:
    with pytest.raises(InvalidParameterError, match="scale must be"):
        ScaleObservation(make_env("docking2d"), scale)
