"""The configurations' rewards and actions are what reaches the PPO and SAC buffers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rta_ablation.rta import FILTER_NAMES
from tests.training.helpers import (
    CLIP,
    TIGHT_DOCKING,
    Recorded,
    collect,
    ppo_overrides,
    sac_overrides,
)

# The spec's table: components of the learning reward per configuration, in the env's order.
DOCKING_LEARNT = {
    "baseline": ("proximity", "terminal"),
    "baseline_punishment": ("proximity", "terminal", "over_speed_limit", "rta_intervening"),
    "rta_no_punishment": ("proximity", "terminal"),
    "rta_punishment": ("proximity", "terminal", "over_speed_limit", "rta_intervening"),
    "rta_corrected_action": ("proximity", "terminal"),
}
PENDULUM_LEARNT = {
    "baseline": ("task",),
    "baseline_punishment": ("task", "rta_intervening", "unsafe"),
    "rta_no_punishment": ("task",),
    "rta_punishment": ("task", "rta_intervening", "unsafe"),
    "rta_corrected_action": ("task",),
}
CONFIGS = tuple(DOCKING_LEARNT)


def _sums(recorded: Recorded, names: tuple[str, ...]) -> np.ndarray:
    out = []
    for info in recorded.infos:
        total = 0.0
        for name in names:
            total += info["components"][name]
        out.append(total)
    return np.array(out)


def _flags(recorded: Recorded, key: str) -> np.ndarray:
    return np.array([i[key] for i in recorded.infos])


def _intervened(recorded: Recorded) -> np.ndarray:
    return np.array([i["rta"] is not None and i["rta"]["intervened"] for i in recorded.infos])


def _rta(recorded: Recorded, key: str) -> np.ndarray:
    return np.array([i["rta"][key] for i in recorded.infos])


def _check_ppo_rewards(learner, recorded: Recorded, names: tuple[str, ...]) -> None:
    buf = recorded.buffer
    expected = _sums(recorded, names)
    truncated = _flags(recorded, "truncated")
    assert truncated.any() and (~truncated).any()
    np.testing.assert_array_equal(
        buf["rewards"][~truncated], expected[~truncated].astype(np.float32)
    )
    # Truncation is bootstrapped by SB3 on top of the rewritten reward: r + γ·V(s_T).
    gamma = learner.model.gamma
    bootstrapped = expected + gamma * buf["terminal_values"]
    np.testing.assert_allclose(
        buf["rewards"][truncated], bootstrapped[truncated], rtol=1e-5, atol=1e-6
    )


def _check_ppo(learner, recorded: Recorded, configuration: str) -> None:
    """Rewards, actions, log-probs and values of a docking PPO rollout, per the spec's table."""
    names = DOCKING_LEARNT[configuration]
    assert learner.components == names
    _check_ppo_rewards(learner, recorded, names)
    buf = recorded.buffer
    over_speed = np.array([i["components"]["over_speed_limit"] != 0.0 for i in recorded.infos])
    truncated = _flags(recorded, "truncated")
    task = _sums(recorded, ("proximity", "terminal")).astype(np.float32)
    punished = buf["rewards"] != task
    if configuration in ("baseline_punishment", "rta_punishment"):
        # Punishment exactly on the steps where a safety component occurred.
        np.testing.assert_array_equal(
            punished[~truncated], (over_speed | _intervened(recorded))[~truncated]
        )
    else:
        assert not punished[~truncated].any()

    # The stored log-prob and value are the policy's for the stored observation and action.
    np.testing.assert_allclose(buf["log_probs"], buf["policy_log_probs"], rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(buf["values"], buf["policy_values"], rtol=1e-5, atol=1e-6)

    if configuration in ("baseline", "baseline_punishment"):
        assert all(i["rta"] is None for i in recorded.infos)  # trained without the RTA
        return
    intervened = _intervened(recorded)
    assert intervened.any() and (~intervened).any()
    u_desired = np.stack(_rta(recorded, "u_desired"))
    u_actual = np.stack(_rta(recorded, "u_actual"))
    clipped = np.clip(buf["actions"], -1.0, 1.0).astype(np.float64)
    if configuration == "rta_corrected_action":
        np.testing.assert_array_equal(
            buf["actions"][intervened], u_actual[intervened].astype(np.float32)
        )
        np.testing.assert_array_equal(clipped[~intervened], u_desired[~intervened])
    else:
        np.testing.assert_array_equal(clipped, u_desired)


@pytest.mark.parametrize("configuration", CONFIGS)
def test_ppo_buffer_holds_the_configuration_transitions(tmp_path: Path, configuration: str) -> None:
    learner, recorded = collect(
        tmp_path,
        env="docking2d",
        algo="ppo",
        rta=CLIP,
        config=configuration,
        overrides=ppo_overrides(env_overrides=TIGHT_DOCKING),
    )
    assert any(i["components"]["over_speed_limit"] != 0.0 for i in recorded.infos)
    _check_ppo(learner, recorded, configuration)


def test_ppo_corrected_log_prob_differs_from_the_agent_action(tmp_path: Path) -> None:
    _, corrected = collect(
        tmp_path,
        env="docking2d",
        algo="ppo",
        rta=CLIP,
        config="rta_corrected_action",
        overrides=ppo_overrides(env_overrides=TIGHT_DOCKING),
    )
    _, plain = collect(
        tmp_path,
        env="docking2d",
        algo="ppo",
        rta=CLIP,
        config="rta_no_punishment",
        overrides=ppo_overrides(env_overrides=TIGHT_DOCKING),
    )
    # Same seed: identical rollouts, so only the stored action and its log-prob differ.
    intervened = _intervened(corrected)
    np.testing.assert_array_equal(intervened, _intervened(plain))
    np.testing.assert_array_equal(corrected.buffer["values"], plain.buffer["values"])
    same = corrected.buffer["log_probs"] == plain.buffer["log_probs"]
    np.testing.assert_array_equal(same, ~intervened)


def test_ppo_pendulum_punishes_unsafe_steps_and_bootstraps_only_truncation(tmp_path: Path) -> None:
    learner, recorded = collect(
        tmp_path,
        env="pendulum",
        algo="ppo",
        config="baseline_punishment",
        overrides=ppo_overrides(**{"ppo.gamma": 0.9, "env_overrides": {"max_steps": 10}}),
    )
    assert learner.components == PENDULUM_LEARNT["baseline_punishment"]
    buf = recorded.buffer
    unsafe = np.array([i["components"]["unsafe"] == -1.0 for i in recorded.infos])
    truncated = _flags(recorded, "truncated")
    terminated = _flags(recorded, "done") & ~truncated
    assert unsafe.any() and truncated.any()
    np.testing.assert_array_equal(unsafe, terminated)
    task = _sums(recorded, ("task",))
    np.testing.assert_array_equal(buf["rewards"][unsafe], (task - 1.0)[unsafe].astype(np.float32))
    _check_ppo_rewards(learner, recorded, PENDULUM_LEARNT["baseline_punishment"])


def _sac_check(learner, recorded: Recorded, names: tuple[str, ...], corrected: bool) -> None:
    replay = learner.model.replay_buffer
    n = len(recorded.infos)
    assert replay.pos == n
    np.testing.assert_array_equal(replay.rewards[:n, 0], _sums(recorded, names).astype(np.float32))
    # Time-limit truncation: stored as a timeout, so SAC bootstraps through it.
    truncated = _flags(recorded, "truncated")
    assert truncated.any()
    np.testing.assert_array_equal(replay.timeouts[:n, 0], truncated.astype(np.float32))
    np.testing.assert_array_equal(replay.dones[:n, 0], _flags(recorded, "done").astype(np.float32))
    if recorded.infos[0]["rta"] is None:
        return
    low, high = learner.train_env.action_space.low, learner.train_env.action_space.high
    scale = lambda u: 2.0 * (u - low) / (high - low) - 1.0  # noqa: E731
    intervened = _intervened(recorded)
    assert intervened.any()
    u_desired = np.stack(_rta(recorded, "u_desired"))
    u_actual = np.stack(_rta(recorded, "u_actual"))
    stored = replay.actions[:n, 0]
    if corrected:
        np.testing.assert_allclose(stored[intervened], scale(u_actual[intervened]), atol=1e-6)
        np.testing.assert_allclose(stored[~intervened], scale(u_desired[~intervened]), atol=1e-6)
    else:
        np.testing.assert_allclose(stored, scale(u_desired), atol=1e-6)
        assert not np.allclose(stored[intervened], scale(u_actual[intervened]), atol=1e-3)


@pytest.mark.parametrize("configuration", CONFIGS)
def test_sac_replay_buffer_holds_the_configuration_transitions(
    tmp_path: Path, configuration: str
) -> None:
    learner, recorded = collect(
        tmp_path,
        env="pendulum",
        algo="sac",
        rta=CLIP,
        config=configuration,
        overrides=sac_overrides(env_overrides={"max_steps": 4}),
    )
    assert learner.components == PENDULUM_LEARNT[configuration]
    _sac_check(
        learner, recorded, PENDULUM_LEARNT[configuration], configuration == "rta_corrected_action"
    )
    rewards = learner.model.replay_buffer.rewards[: len(recorded.infos), 0]
    task = _sums(recorded, ("task",)).astype(np.float32)
    unsafe = np.array([i["components"]["unsafe"] != 0.0 for i in recorded.infos])
    if configuration == "rta_punishment":
        # Every safety component that occurs: interventions, and falls the (test) RTA missed.
        assert _intervened(recorded).any()
        np.testing.assert_array_equal(rewards != task, _intervened(recorded) | unsafe)
    elif configuration == "baseline_punishment":
        assert unsafe.any()
        np.testing.assert_array_equal(rewards != task, unsafe)
    else:
        np.testing.assert_array_equal(rewards, task)


def test_sac_docking_punishes_every_safety_component(tmp_path: Path) -> None:
    learner, recorded = collect(
        tmp_path,
        env="docking2d",
        algo="sac",
        rta=CLIP,
        config="rta_punishment",
        overrides=sac_overrides(env_overrides=TIGHT_DOCKING),
    )
    _sac_check(learner, recorded, DOCKING_LEARNT["rta_punishment"], corrected=False)
    over_speed = np.array([i["components"]["over_speed_limit"] != 0.0 for i in recorded.infos])
    assert over_speed.any()


def test_punished_components_are_configurable(tmp_path: Path) -> None:
    learner, recorded = collect(
        tmp_path,
        env="docking2d",
        algo="sac",
        rta=CLIP,
        config="rta_punishment",
        overrides=sac_overrides(env_overrides=TIGHT_DOCKING, punished=["rta_intervening"]),
    )
    assert learner.config.punished == ("rta_intervening",)
    assert learner.components == ("proximity", "terminal", "rta_intervening")
    _sac_check(learner, recorded, learner.components, corrected=False)


@pytest.mark.parametrize("filter_name", FILTER_NAMES)
@pytest.mark.parametrize("configuration", ["rta_punishment", "rta_corrected_action"])
def test_ppo_with_the_real_docking_filters(
    tmp_path: Path, filter_name: str, configuration: str
) -> None:
    learner, recorded = collect(
        tmp_path,
        env="docking2d",
        algo="ppo",
        rta=filter_name,
        config=configuration,
        overrides=ppo_overrides(env_overrides=TIGHT_DOCKING),
    )
    _check_ppo(learner, recorded, configuration)


@pytest.mark.parametrize("filter_name", FILTER_NAMES)
def test_sac_with_the_real_docking_filters(tmp_path: Path, filter_name: str) -> None:
    learner, recorded = collect(
        tmp_path,
        env="docking3d",
        algo="sac",
        rta=filter_name,
        config="rta_corrected_action",
        overrides=sac_overrides(env_overrides=TIGHT_DOCKING),
    )
    _sac_check(learner, recorded, DOCKING_LEARNT["rta_corrected_action"], corrected=True)


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_pendulum_implicit_simplex_punishes_each_intervention(tmp_path: Path, algo: str) -> None:
    overrides = (ppo_overrides if algo == "ppo" else sac_overrides)(env_overrides={"max_steps": 30})
    learner, recorded = collect(
        tmp_path,
        env="pendulum",
        algo=algo,
        rta="implicit_simplex",
        config="rta_punishment",
        overrides=overrides,
    )
    intervened = _intervened(recorded)
    assert intervened.any() and (~intervened).any()
    task = _sums(recorded, ("task",))
    expected = (task - 1.0 * intervened).astype(np.float32)
    if algo == "ppo":
        truncated = _flags(recorded, "truncated")
        np.testing.assert_array_equal(recorded.buffer["rewards"][~truncated], expected[~truncated])
    else:
        n = len(recorded.infos)
        np.testing.assert_array_equal(learner.model.replay_buffer.rewards[:n, 0], expected)
