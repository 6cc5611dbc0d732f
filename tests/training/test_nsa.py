"""Configuration `nsa`: the SAC replay buffer holds the executed and the estimated transition."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback, CallbackList

from rta_ablation.envs.docking import cwh_continuous, discretize
from rta_ablation.experiment.grid import GridError, parse_grid, plan_grid
from rta_ablation.training import RunSpec, TrainingConfigError, build_learner, resolve_config
from rta_ablation.training.run import train
from rta_ablation.training.run_folder import CONFIG_FILE
from rta_ablation.training.sb3_hooks import EstimatedTransitionReplayBuffer, TransitionRewriter
from tests.training.helpers import CLIP, TIGHT_DOCKING, sac_overrides


class _StateLog:
    """Forwards to a filter and logs the state each `filter` call sees (the step's state)."""

    def __init__(self, rta: Any) -> None:
        self.rta, self.name, self.states = rta, rta.name, []

    def filter(self, state: np.ndarray, u_desired: np.ndarray) -> Any:
        self.states.append(np.array(state))
        return self.rta.filter(state, u_desired)

    def predict(self, state: np.ndarray, u_desired: np.ndarray) -> np.ndarray:
        return self.rta.predict(state, u_desired)

    def reset(self) -> None:
        self.rta.reset()

    def backup(self, state: np.ndarray) -> np.ndarray:
        return self.rta.backup(state)


@dataclass
class _Step:
    row: int
    buffer_action: np.ndarray
    u_desired: np.ndarray
    u_actual: np.ndarray
    intervened: bool
    episode_step: int


@dataclass
class _Log:
    steps: list[_Step] = field(default_factory=list)


class _Before(BaseCallback):
    """Runs before the rewriter: the buffer row the step will take and SB3's own action."""

    def __init__(self, log: _Log) -> None:
        super().__init__()
        self.log, self._episode_step = log, 0

    def _on_step(self) -> bool:
        info = self.locals["infos"][0]
        self._episode_step += 1
        self.log.steps.append(
            _Step(
                row=self.model.replay_buffer.pos,
                buffer_action=self.locals["buffer_actions"][0].copy(),
                u_desired=np.array(info["rta"]["u_desired"]),
                u_actual=np.array(info["rta"]["u_actual"]),
                intervened=bool(info["rta"]["intervened"]),
                episode_step=self._episode_step,
            )
        )
        if self.locals["dones"][0]:
            self._episode_step = 0
        return True


def _collect(steps: int, **spec: Any) -> tuple[Any, _Log, list[np.ndarray]]:
    config, _ = resolve_config(RunSpec(algo="sac", config="nsa", **spec))
    learner = build_learner(config)
    states = _StateLog(learner.train_env.rta)
    learner.train_env.rta = states
    log = _Log()
    learner.model.learn(steps, callback=CallbackList([_Before(log), learner.rewriter]))
    return learner, log, states.states


def _pendulum_expectation(state: np.ndarray, u: np.ndarray, step: int) -> dict[str, Any]:
    """The predicted transition by hand: Gymnasium's pendulum update with the paper's limits."""
    torque = min(max(float(u[0]), -15.0), 15.0)
    theta, omega = float(state[0]), float(state[1])
    omega = omega + (-15.0 * math.sin(theta + math.pi) + 3.0 * torque) * 0.05
    omega = min(max(omega, -60.0), 60.0)
    theta = ((theta + omega * 0.05 + math.pi) % (2 * math.pi)) - math.pi
    terminated = abs(theta) > 1.0
    return {
        "next_obs": np.array([math.cos(theta), math.sin(theta), omega], dtype=np.float32),
        "reward": 5.0 - (theta**2 + 0.1 * omega**2 + 0.001 * torque**2),
        "done": terminated or step >= 200,
        "timeout": not terminated and step >= 200,
    }


def _docking_expectation(state: np.ndarray, u: np.ndarray, step: int) -> dict[str, Any]:
    """The predicted 2D docking transition by hand (Euler CWH, TIGHT_DOCKING's 30 steps, the
    literal task)."""
    a, b = discretize(*cwh_continuous(2, 0.001027, 12.0), 1.0, "euler")
    nxt = a @ state + b @ np.clip(u, -1.0, 1.0)
    d_before, d_after = float(np.linalg.norm(state[:2])), float(np.linalg.norm(nxt[:2]))
    assert 20.0 < d_after < 200.0  # neither docked, crashed nor out of bounds
    timeout = step >= TIGHT_DOCKING["max_steps"]
    return {
        "next_obs": nxt.astype(np.float32),
        "reward": 0.0125 * (d_before - d_after) + (-1.0 if timeout else 0.0),
        "done": timeout,
        "timeout": timeout,
    }


def _scale(model: Any, u: np.ndarray) -> np.ndarray:
    return model.policy.scale_action(u.astype(np.float32))


def _check_buffer(learner: Any, log: _Log, states: list[np.ndarray], expect: Any) -> int:
    """Check every row of a collect-only nsa buffer; return the intervening steps' count."""
    model = learner.model
    buf = model.replay_buffer
    assert isinstance(buf, EstimatedTransitionReplayBuffer) and not buf.full
    assert len(states) == len(log.steps)
    intervened = [s for s in log.steps if s.intervened]
    assert intervened and len(intervened) < len(log.steps)
    # One row per step, one more per intervening step, in step order.
    rows = [s.row for s in log.steps]
    assert rows[0] == 0
    assert [b - a for a, b in itertools.pairwise(rows)] == [
        2 if s.intervened else 1 for s in log.steps[:-1]
    ]
    assert buf.pos == len(log.steps) + len(intervened) == rows[-1] + 1 + log.steps[-1].intervened
    assert buf.estimated_count == len(intervened)
    for step, state in zip(log.steps, states, strict=True):
        k = step.row
        # The executed transition holds u_b on intervening steps, the agent's action otherwise.
        if step.intervened:
            np.testing.assert_allclose(buf.actions[k, 0], _scale(model, step.u_actual), atol=1e-6)
        else:
            np.testing.assert_array_equal(buf.actions[k, 0], step.buffer_action)
        if not step.intervened:
            continue
        e = k + 1
        want = expect(state, step.u_desired, step.episode_step)
        np.testing.assert_array_equal(buf.observations[e], buf.observations[k])
        np.testing.assert_array_equal(buf.actions[e, 0], step.buffer_action)
        np.testing.assert_allclose(buf.actions[e, 0], _scale(model, step.u_desired), atol=1e-6)
        np.testing.assert_allclose(buf.next_observations[e, 0], want["next_obs"], atol=1e-6)
        assert buf.rewards[e, 0] == pytest.approx(want["reward"], abs=1e-5)
        assert buf.dones[e, 0] == float(want["done"])
        assert buf.timeouts[e, 0] == float(want["timeout"])
    return len(intervened)


def test_pendulum_buffer_holds_one_estimated_transition_per_intervention() -> None:
    learner, log, states = _collect(
        300, env="pendulum", rta="implicit_simplex", overrides=sac_overrides(300)
    )
    assert learner.components == ("task",)
    _check_buffer(learner, log, states, _pendulum_expectation)
    # Some predicted states are beyond the angle limit: terminal transitions the agent never
    # executed (the executed ones never are: the RTA kept every step safe).
    buf = learner.model.replay_buffer
    estimated = np.array([s.row + 1 for s in log.steps if s.intervened])
    executed = np.array([s.row for s in log.steps])
    assert buf.dones[estimated, 0].sum() > 0
    assert np.all(buf.dones[executed, 0] == buf.timeouts[executed, 0])


@pytest.mark.parametrize("rta", ["implicit_simplex", "explicit_simplex", "implicit_asif"])
def test_docking_buffer_holds_one_estimated_transition_per_intervention(rta: str) -> None:
    # The hand expectation is the literal task's: raw observations, limit from the origin.
    overrides = sac_overrides(200, task_variant="literal", env_overrides=TIGHT_DOCKING)
    learner, log, states = _collect(200, env="docking2d", rta=rta, overrides=overrides)
    assert learner.components == ("proximity", "terminal")
    _check_buffer(learner, log, states, _docking_expectation)


def test_two_rows_per_intervening_step_count_against_the_capacity() -> None:
    learner, log, _ = _collect(
        300,
        env="pendulum",
        rta="implicit_simplex",
        overrides=sac_overrides(300, **{"sac.buffer_size": 64}),
    )
    buf = learner.model.replay_buffer
    added = len(log.steps) + sum(s.intervened for s in log.steps)
    assert buf.full and buf.pos == added % 64
    last = log.steps[-1]
    newest = (buf.pos - 1) % 64
    assert newest == (last.row + last.intervened) % 64


def test_nsa_trains_with_the_lean_update() -> None:
    overrides = sac_overrides(120, **{"sac.learning_starts": 20})
    config, _ = resolve_config(
        RunSpec(
            env="pendulum", algo="sac", rta="implicit_simplex", config="nsa", overrides=overrides
        )
    )
    learner = build_learner(config)
    assert learner.model._lean_eligible
    learner.model.learn(config.total_timesteps, callback=learner.rewriter)
    assert learner.model._n_updates > 0
    assert learner.model.replay_buffer.estimated_count > 0


def test_a_run_records_nsa_and_evaluates(tmp_path: Path) -> None:
    result = train(
        RunSpec(
            env="pendulum",
            algo="sac",
            rta="implicit_simplex",
            config="nsa",
            out_dir=tmp_path,
            overrides=sac_overrides(100),
        )
    )
    text = (result.run_dir / CONFIG_FILE).read_text(encoding="utf-8")
    assert "configuration: nsa" in text and "punished: []" in text
    assert {row.eval_rta for row in result.final_rows} == {True, False}
    assert {row.config for row in result.final_rows} == {"nsa"}


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        (
            {"env": "pendulum", "algo": "ppo", "rta": "implicit_simplex"},
            r"configuration 'nsa' needs an off-policy algorithm \(sac\); 'ppo' learns only",
        ),
        (
            {"env": "docking2d", "algo": "sac", "rta": CLIP},
            r"needs the RTA's one-step prediction, which 'clip_test' on Docking2DEnv lacks: "
            r"filter 'clip_test' has no one-step prediction .*filters that have it: "
            r"\['explicit_simplex', 'implicit_simplex', 'explicit_asif', 'implicit_asif'\]",
        ),
        ({"env": "pendulum", "algo": "sac", "rta": "none"}, "'nsa' trains with an RTA"),
        (
            {
                "env": "pendulum",
                "algo": "sac",
                "rta": "implicit_simplex",
                "overrides": {"punished": ["unsafe"]},
            },
            "configuration 'nsa' does not punish",
        ),
    ],
)
def test_nsa_refuses_what_cannot_estimate(spec: dict[str, Any], message: str) -> None:
    with pytest.raises(TrainingConfigError, match=message):
        resolve_config(RunSpec(config="nsa", **spec))


def test_grid_blocks_reach_nsa_and_name_the_block_they_cannot_run() -> None:
    block = {"env": "pendulum", "algo": "sac", "rta": "implicit_simplex", "config": "nsa"}
    grid = {"name": "nsa", "seeds": [1], "blocks": [block]}
    (agent,) = plan_grid(parse_grid(grid)).agents
    assert agent.config.configuration == "nsa" and agent.config.punished == ()
    with pytest.raises(GridError, match=r"blocks\[0\].*needs an off-policy algorithm"):
        plan_grid(parse_grid({**grid, "blocks": [{**block, "algo": "ppo"}]}))


def test_the_buffer_and_rewriter_refuse_what_they_cannot_store() -> None:
    box = spaces.Box(-1.0, 1.0, (2,))
    with pytest.raises(ValueError, match="optimize_memory_usage=False"):
        EstimatedTransitionReplayBuffer(
            16, box, box, optimize_memory_usage=True, handle_timeout_termination=False
        )
    with pytest.raises(ValueError, match="n_envs=2"):
        EstimatedTransitionReplayBuffer(16, box, box, n_envs=2)
    config, _ = resolve_config(
        RunSpec(
            env="pendulum",
            algo="sac",
            rta="implicit_simplex",
            config="rta_corrected_action",
            overrides=sac_overrides(10),
        )
    )
    learner = build_learner(config)
    rewriter = TransitionRewriter(("task",), True, estimated=True)
    with pytest.raises(TypeError, match="EstimatedTransitionReplayBuffer"):
        learner.model.learn(10, callback=rewriter)
