"""The pendulum: Gymnasium's Pendulum-v1 update, the paper's reward, episode ends, starts."""

from __future__ import annotations

import math

import numpy as np
import pytest
from gymnasium.envs.classic_control.pendulum import PendulumEnv as GymPendulumEnv

from rta_ablation.envs import PendulumEnv, PendulumParams, wrap_angle


def gym_pendulum() -> GymPendulumEnv:
    """Gymnasium's Pendulum-v1 with the paper's torque and speed limits."""
    env = GymPendulumEnv(g=10.0)
    env.max_torque = 15.0
    env.max_speed = 60.0
    return env


def random_cases(count: int, seed: int) -> np.ndarray:
    """Rows [θ, ω, u]: any angle, speeds over the whole range and within 1 rad/s of the cap,
    torques up to twice the bound."""
    rng = np.random.default_rng(seed)
    theta = rng.uniform(-math.pi, math.pi, count)
    omega = rng.uniform(-60.0, 60.0, count)
    near_cap = rng.random(count) < 0.3
    omega[near_cap] = np.sign(omega[near_cap]) * rng.uniform(59.0, 60.0, near_cap.sum())
    torque = rng.uniform(-30.0, 30.0, count)
    return np.stack([theta, omega, torque], axis=1)


def test_step_equals_gymnasium_pendulum_v1() -> None:
    ours = PendulumEnv(reward_state="pre")
    theirs = gym_pendulum()
    theirs.reset(seed=0)
    capped = clipped = 0
    for theta, omega, u in random_cases(2000, seed=3):
        ours.reset(options={"state": [theta, omega]})
        theirs.state = np.array([theta, omega])
        # float64 torques: Gymnasium would compute partly in float32 from a float32 action.
        _, reward, _, _, _ = ours.step(np.array([u]))
        _, their_reward, _, _, _ = theirs.step(np.array([u]))
        their_theta, their_omega = theirs.state
        our_theta, our_omega = ours.state
        assert our_omega == pytest.approx(their_omega, abs=1e-12)
        # Ours wraps θ to [−π, π), Gymnasium does not: compare the angular difference.
        assert abs(wrap_angle(our_theta - their_theta)) < 1e-12
        assert -math.pi <= our_theta < math.pi
        assert reward == pytest.approx(5.0 + their_reward, abs=1e-10)
        capped += abs(our_omega) == 60.0
        clipped += abs(u) > 15.0
    # The cases reach both saturations, so the comparison covers them.
    assert capped > 100
    assert clipped > 500


def test_post_step_reward_on_hand_built_states() -> None:
    env = PendulumEnv()
    # From rest upright with u = 2: ω' = 3·2·0.05 = 0.3, θ' = 0.3·0.05 = 0.015,
    # r = 5 − (0.015² + 0.1·0.3² + 0.001·2²) = 5 − 0.013225.
    env.reset(options={"state": [0.0, 0.0]})
    obs, reward, terminated, truncated, info = env.step(np.array([2.0], dtype=np.float32))
    assert env.state == pytest.approx([0.015, 0.3], abs=1e-12)
    assert reward == pytest.approx(4.986775, abs=1e-12)
    assert info["reward_components"] == pytest.approx(
        {"task": 4.986775, "rta_intervening": 0.0, "unsafe": 0.0}, abs=1e-12
    )
    assert obs == pytest.approx([math.cos(0.015), math.sin(0.015), 0.3], abs=1e-6)
    assert (terminated, truncated, info["termination_reason"]) == (False, False, None)
    # Gravity alone at θ = π/6 (sin = 0.5): ω' = 15·0.5·0.05 = 0.375, θ' = π/6 + 0.01875.
    env.reset(options={"state": [math.pi / 6, 0.0]})
    _, reward, _, _, _ = env.step(np.array([0.0], dtype=np.float32))
    assert env.state == pytest.approx([math.pi / 6 + 0.01875, 0.375], abs=1e-12)
    assert reward == pytest.approx(5.0 - ((math.pi / 6 + 0.01875) ** 2 + 0.1 * 0.375**2))
    assert reward == pytest.approx(4.691795305607, abs=1e-9)


def test_pre_step_reward_scores_the_state_before_the_step() -> None:
    env = PendulumEnv(reward_state="pre")
    env.reset(options={"state": [0.2, -1.0]})
    _, reward, _, _, _ = env.step(np.array([3.0], dtype=np.float32))
    assert reward == pytest.approx(5.0 - (0.04 + 0.1 + 0.009), abs=1e-12)


def test_torque_beyond_the_bound_is_clipped_in_dynamics_and_reward() -> None:
    env = PendulumEnv()
    env.reset(options={"state": [0.0, 0.0]})
    _, reward, _, _, _ = env.step(np.array([40.0], dtype=np.float32))
    # u = 15: ω' = 45·0.05 = 2.25, θ' = 0.1125.
    assert env.state == pytest.approx([0.1125, 2.25], abs=1e-12)
    assert reward == pytest.approx(5.0 - (0.1125**2 + 0.1 * 2.25**2 + 0.001 * 225.0), abs=1e-12)


def test_violation_terminates_as_unsafe() -> None:
    env = PendulumEnv()
    # ω' = 1 + 15·sin(0.99)·0.05 ≈ 1.627, θ' = 0.99 + 0.05·ω' ≈ 1.0714 > 1.
    env.reset(options={"state": [0.99, 1.0]})
    _, reward, terminated, truncated, info = env.step(np.array([0.0], dtype=np.float32))
    assert (terminated, truncated) == (True, False)
    assert info["termination_reason"] == "unsafe"
    assert info["is_success"] is False
    assert info["violation"] is True
    assert info["constraints"]["angle_limit"] == pytest.approx(1.0 - 1.0713509742, abs=1e-9)
    assert info["reward_components"]["unsafe"] == -1.0
    # The safety component is reported but not part of the returned (evaluation) reward.
    assert reward == pytest.approx(3.587487850, abs=1e-9)
    assert reward == info["reward_components"]["task"]


def test_on_the_limit_is_still_safe() -> None:
    # φ = 1 − |θ| = 0 on the limit: admissible (φ ≥ 0), not a violation.
    env = PendulumEnv()
    _, info = env.reset(options={"state": [-1.0, 0.0]})
    assert info["constraints"] == {"angle_limit": 0.0}
    assert info["violation"] is False


def test_two_hundred_safe_steps_truncate_as_success() -> None:
    env = PendulumEnv()
    env.reset(seed=5)
    for step in range(1, 201):
        theta, omega = env.state
        # A PD law keeps the pendulum near upright (closed loop ω̇ ≈ −15θ − 6ω).
        u = np.array([-10.0 * theta - 2.0 * omega], dtype=np.float32)
        _, _, terminated, truncated, info = env.step(u)
        assert not terminated
        if step < 200:
            assert (truncated, info["is_success"], info["termination_reason"]) == (
                False,
                False,
                None,
            )
    assert truncated is True
    assert info["is_success"] is True
    assert info["termination_reason"] == "timeout"


def test_reward_is_at_most_five_per_step_reached_upright_at_rest() -> None:
    # 5 per step is the maximum, so 200 steps give at most the paper's 1000.
    env = PendulumEnv()
    env.reset(options={"state": [0.0, 0.0]})
    _, reward, _, _, _ = env.step(np.array([0.0], dtype=np.float32))
    assert reward == pytest.approx(5.0, abs=1e-12)
    assert reward <= 5.0


def start_state(env: PendulumEnv, seed: int) -> np.ndarray:
    env.reset(seed=seed)
    return env.state


def test_initial_states_cover_the_initial_set_only() -> None:
    env = PendulumEnv()
    starts = np.array([start_state(env, seed) for seed in range(500)])
    assert np.all(np.abs(starts[:, 0]) <= 0.8)
    assert np.all(np.abs(starts[:, 1]) <= 1.0)
    # Spread over the whole set, not a sub-interval of it.
    assert starts[:, 0].min() < -0.75 and starts[:, 0].max() > 0.75
    assert starts[:, 1].min() < -0.95 and starts[:, 1].max() > 0.95


def test_observation_is_cos_sin_omega() -> None:
    env = PendulumEnv()
    obs, _ = env.reset(options={"state": [-2.5, 7.0]})
    assert obs.dtype == np.float32
    assert obs == pytest.approx([math.cos(-2.5), math.sin(-2.5), 7.0], abs=1e-6)


def test_reset_state_is_wrapped() -> None:
    env = PendulumEnv()
    env.reset(options={"state": [3 * math.pi / 2, 0.0]})
    assert env.state[0] == pytest.approx(-math.pi / 2, abs=1e-12)


def test_params_are_a_frozen_dataclass_with_paper_defaults() -> None:
    p = PendulumParams()
    assert (p.g, p.length, p.mass, p.dt, p.max_torque, p.max_speed) == (
        10.0,
        1.0,
        1.0,
        0.05,
        15.0,
        60.0,
    )
    assert (p.theta_limit, p.init_theta, p.init_omega, p.max_steps) == (1.0, 0.8, 1.0, 200)
    with pytest.raises(AttributeError):
        p.g = 9.81  # type: ignore[misc]
