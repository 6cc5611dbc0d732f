"""The task's speed limit with a distance offset, scaled observations and named variants."""

from __future__ import annotations

import numpy as np
import pytest

from rta_ablation.envs import (
    TASK_VARIANTS,
    DockingEnv,
    InvalidParameterError,
    make_env,
    variant_overrides,
)

N = 0.001027


@pytest.mark.parametrize("dim", [2, 3])
def test_offset_limit_reaches_the_docking_speed_at_the_region_edge(dim: int) -> None:
    env = DockingEnv(dim=dim, speed_limit_offset=20.0)
    limit = env.constraints[0]
    assert limit.limit(20.0) == pytest.approx(0.2)  # type: ignore[attr-defined]
    assert limit.limit(5.0) == pytest.approx(0.2)  # type: ignore[attr-defined]
    assert limit.limit(120.0) == pytest.approx(0.2 + 2 * N * 100.0)  # type: ignore[attr-defined]
    # Offset 0 is the paper's φ1 = 0.2 + 2n·d − ν.
    assert DockingEnv(dim=dim).constraints[0].limit(120.0) == pytest.approx(0.2 + 2 * N * 120.0)  # type: ignore[attr-defined]


def test_over_speed_penalty_violations_and_gradient_use_the_offset_limit() -> None:
    # At 30 m moving inward at 0.23 m/s: under the paper's limit (0.2 + 2n·30 ≈ 0.2616) the
    # step is legal; under the offset limit (0.2 + 2n·10 ≈ 0.2205) it is over by ≈ 0.0095.
    literal, offset = DockingEnv(dim=2), DockingEnv(dim=2, speed_limit_offset=20.0)
    rows = {}
    for name, env in (("literal", literal), ("offset", offset)):
        env.reset(options={"state": [30.0, 0.0, -0.23, 0.0]})
        _, reward, _, _, info = env.step(np.zeros(2))
        rows[name] = (reward, info)
    # Euler step: x' = x + ẋ, ẋ' = ẋ + 3n²x, ẏ' = ẏ − 2nẋ.
    d, v = 30.0 - 0.23, np.hypot(-0.23 + 3 * N**2 * 30.0, 2 * N * 0.23)
    assert rows["literal"][1]["reward_components"]["over_speed_limit"] == 0.0
    assert not rows["literal"][1]["violation"]
    over = rows["offset"][1]["reward_components"]["over_speed_limit"]
    assert over == pytest.approx(-0.1 - 0.1 * (v - (0.2 + 2 * N * (d - 20.0))), abs=1e-9)
    assert rows["offset"][1]["violation"]
    assert rows["offset"][1]["constraints"]["speed_limit"] < 0.0
    # Inside the offset the limit is flat: no position gradient.
    g = offset.constraints[0].gradient(np.array([10.0, 0.0, -0.1, 0.0]))
    np.testing.assert_allclose(g, [0.0, 0.0, 1.0, 0.0])
    g = offset.constraints[0].gradient(np.array([30.0, 0.0, -0.1, 0.0]))
    np.testing.assert_allclose(g, [2 * N, 0.0, 1.0, 0.0])


@pytest.mark.parametrize("dim", [2, 3])
def test_scaled_observations_divide_the_state_and_leave_the_plant_alone(dim: int) -> None:
    raw = DockingEnv(dim=dim)
    scaled = DockingEnv(dim=dim, observation_scale=[100.0, 0.5])
    o_raw, _ = raw.reset(seed=3)
    o_scaled, _ = scaled.reset(seed=3)
    scale = np.array([100.0] * dim + [0.5] * dim, dtype=np.float32)
    np.testing.assert_allclose(o_scaled, o_raw / scale, rtol=1e-6)
    np.testing.assert_array_equal(raw.state, scaled.state)
    u = np.full(dim, 0.7)
    a, b = raw.step(u), scaled.step(u)
    np.testing.assert_allclose(b[0], a[0] / scale, rtol=1e-6)
    assert a[1:4] == b[1:4]
    np.testing.assert_array_equal(raw.state, scaled.state)
    assert scaled.observation_space.contains(b[0])
    assert scaled.observation_space.high[0] == pytest.approx(4.0)
    assert scaled.params.observation_scale == (100.0, 0.5)


@pytest.mark.parametrize(
    ("overrides", "key"),
    [
        ({"speed_limit_offset": -1.0}, "speed_limit_offset"),
        ({"speed_limit_offset": 100.0}, "speed_limit_offset"),
        ({"speed_limit_offset": float("nan")}, "speed_limit_offset"),
        ({"observation_scale": [100.0]}, "observation_scale"),
        ({"observation_scale": [100.0, 0.0]}, "observation_scale"),
        ({"observation_scale": "big"}, "observation_scale"),
    ],
)
def test_bad_new_parameters_are_named(overrides: dict, key: str) -> None:
    with pytest.raises(InvalidParameterError, match=key):
        DockingEnv(dim=2, **overrides)


def test_variants_name_their_env_parameters() -> None:
    assert set(TASK_VARIANTS) == {"literal", "act3"}
    assert variant_overrides("literal", "docking2d") == {}
    assert variant_overrides("act3", "pendulum") == {}
    act3 = variant_overrides("act3", "docking3d")
    assert act3 == {"speed_limit_offset": 20.0, "observation_scale": [100.0, 0.5]}
    env = make_env("docking3d", **act3).unwrapped
    assert env.params.speed_limit_offset == 20.0
    with pytest.raises(InvalidParameterError, match=r"unknown task_variant 'act4'.*literal"):
        variant_overrides("act4", "docking2d")
