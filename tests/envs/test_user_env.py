"""The user-defined env of docs/interface.md: it provides the RTA interface and runs."""

from __future__ import annotations

import re
import sys
import types
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from rta_ablation.envs import (
    INTERVENTION_TERM,
    Constraint,
    Dynamics,
    RewardTerm,
    SafeControlEnv,
    constraint_values,
)
from rta_ablation.rta.base import RTAFilter, RTAResult
from rta_ablation.rta.wrapper import RTAWrapper

DOC = Path(__file__).resolve().parents[2] / "docs" / "interface.md"

# --- docs example begin: env (docs/interface.md shows this code verbatim) ---


@dataclass(frozen=True)
class PositionLimit:
    """Keep the cart within |p| ≤ limit: φ = limit − |p| (m)."""

    limit: float
    name: str = "position_limit"

    def __call__(self, state: np.ndarray) -> float:
        return float(self.limit - abs(state[0]))

    def gradient(self, state: np.ndarray) -> np.ndarray:
        return np.array([-np.sign(state[0]), 0.0])


class DoubleIntegratorDynamics:
    """Unit mass on a line: p' = p + v·dt + u·dt²/2, v' = v + u·dt, force u (N) saturated."""

    state_dim = 2
    action_dim = 1

    def __init__(self, dt: float = 0.1, max_force: float = 1.0) -> None:
        self.dt = dt
        self.action_low = np.array([-max_force])
        self.action_high = np.array([max_force])

    def step(self, state: np.ndarray, action: np.ndarray) -> np.ndarray:
        u = float(np.clip(action[0], self.action_low[0], self.action_high[0]))
        p, v = float(state[0]), float(state[1])
        return np.array([p + v * self.dt + 0.5 * u * self.dt**2, v + u * self.dt])


class DoubleIntegratorEnv(gym.Env[np.ndarray, np.ndarray]):
    """Bring a unit mass to rest at p = 0 without leaving |p| ≤ 1 m; 100 steps of 0.1 s."""

    def __init__(self, max_steps: int = 100) -> None:
        self.max_steps = max_steps
        self._dynamics = DoubleIntegratorDynamics()
        self._constraints = (PositionLimit(limit=1.0),)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        # |v| grows by at most 0.1 m/s per step: 10 m/s bounds a 100-step episode from rest.
        high = np.array([2.0, 10.0], dtype=np.float32)
        self.observation_space = gym.spaces.Box(-high, high, dtype=np.float32)
        self._state = np.zeros(2)
        self._steps = 0

    # The four members an RTA reads.
    @property
    def state(self) -> np.ndarray:
        return self._state.copy()

    @property
    def dynamics(self) -> DoubleIntegratorDynamics:
        return self._dynamics

    @property
    def constraints(self) -> tuple[PositionLimit, ...]:
        return self._constraints

    @property
    def reward_terms(self) -> dict[str, RewardTerm]:
        return {
            "task": RewardTerm("task", in_return=True),
            INTERVENTION_TERM: RewardTerm("safety", in_return=False, penalty=-0.1),
        }

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        if options and "state" in options:
            self._state = np.array(options["state"], dtype=np.float64)
        else:
            self._state = np.array([self.np_random.uniform(-0.5, 0.5), 0.0])
        self._steps = 0
        return self._state.astype(np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self._state = self._dynamics.step(self._state, np.asarray(action, dtype=np.float64))
        self._steps += 1
        values = constraint_values(self._constraints, self._state)
        violation = any(v < 0.0 for v in values.values())
        components = {"task": -float(self._state[0] ** 2), INTERVENTION_TERM: 0.0}
        terminated = violation
        truncated = not terminated and self._steps >= self.max_steps
        reason = "unsafe" if terminated else ("timeout" if truncated else None)
        info = {
            "constraints": values,
            "violation": violation,
            "reward_components": components,
            "is_success": truncated,
            "termination_reason": reason,
        }
        reward = sum(v for k, v in components.items() if self.reward_terms[k].in_return)
        return self._state.astype(np.float32), reward, terminated, truncated, info


# --- docs example end ---

# --- docs example begin: filter ---


class BrakingSimplex:
    """Explicit simplex: keep u_desired unless the mass could then no longer stop inside the
    limit, else brake at full force (the backup)."""

    name = "braking_simplex"

    def __init__(self, dynamics: DoubleIntegratorDynamics, limit: float) -> None:
        self.dynamics = dynamics
        self.limit = limit
        self.max_force = float(dynamics.action_high[0])

    def reset(self) -> None:
        """No memory between steps."""

    def backup(self, state: np.ndarray) -> np.ndarray:
        return np.array([-np.sign(state[1]) * self.max_force])

    def filter(self, state: np.ndarray, u_desired: np.ndarray) -> RTAResult:
        p, v = self.dynamics.step(state, u_desired)
        stopping_point = p + v * abs(v) / (2.0 * self.max_force)  # unit mass
        if abs(stopping_point) <= self.limit:
            return RTAResult(u_actual=np.asarray(u_desired, dtype=np.float64), intervened=False)
        return RTAResult(u_actual=self.backup(state), intervened=True, backup_used=True)


# --- docs example end ---


def doc_code_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", DOC.read_text(encoding="utf-8"), re.S)


def test_doc_shows_these_examples_verbatim() -> None:
    source = Path(__file__).read_text(encoding="utf-8")
    marked = r"^# --- docs example begin[^\n]*\n(.*?)^# --- docs example end"
    examples = re.findall(marked, source, re.S | re.M)
    assert len(examples) == 2
    blocks = [block.strip() for block in doc_code_blocks()]
    for example in examples:
        assert example.strip() in blocks


def test_doc_code_runs_on_its_own(monkeypatch: pytest.MonkeyPatch) -> None:
    """The doc's blocks, run in order as a fresh module (so its imports are complete too)."""
    module = types.ModuleType("interface_doc_example")
    # dataclasses resolve the class's module through sys.modules.
    monkeypatch.setitem(sys.modules, module.__name__, module)
    exec("\n".join(doc_code_blocks()), module.__dict__)
    env = module.DoubleIntegratorEnv()
    assert isinstance(env, SafeControlEnv)
    env.reset(seed=0)
    env.step(np.zeros(1, dtype=np.float32))


def test_example_provides_the_rta_interface() -> None:
    env = DoubleIntegratorEnv()
    assert isinstance(env, SafeControlEnv)
    assert isinstance(env.dynamics, Dynamics)
    assert all(isinstance(c, Constraint) for c in env.constraints)


def test_example_passes_the_gymnasium_checker_without_warnings() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # Unregistered, so it has no spec to build other render modes from.
        check_env(DoubleIntegratorEnv(), skip_render_check=True)


def test_example_rollout() -> None:
    env = DoubleIntegratorEnv(max_steps=3)
    env.reset(options={"state": [0.9, 0.0]})
    push = np.array([1.0], dtype=np.float32)
    # p' = 0.9 + 0.5·1·0.01 = 0.905, v' = 0.1; r = −0.905².
    obs, reward, terminated, truncated, info = env.step(push)
    assert obs == pytest.approx([0.905, 0.1], abs=1e-6)
    assert env.state == pytest.approx([0.905, 0.1], abs=1e-12)
    assert reward == pytest.approx(-(0.905**2), abs=1e-12)
    assert info["constraints"] == pytest.approx({"position_limit": 0.095}, abs=1e-12)
    assert (terminated, truncated, info["termination_reason"]) == (False, False, None)
    # p'' = 0.905 + 0.01 + 0.005 = 0.92; then 0.92 + 0.02 + 0.005 = 0.945: safe to the limit.
    env.step(push)
    _, _, terminated, truncated, info = env.step(push)
    assert env.state == pytest.approx([0.945, 0.3], abs=1e-12)
    assert (terminated, truncated, info["termination_reason"], info["is_success"]) == (
        False,
        True,
        "timeout",
        True,
    )
    # From p = 0.98 at 0.5 m/s a push reaches p = 1.035, outside the set: terminated as unsafe.
    env.reset(options={"state": [0.98, 0.5]})
    _, _, terminated, _, info = env.step(push)
    assert (terminated, info["termination_reason"], info["violation"]) == (True, "unsafe", True)
    assert env.constraints[0].gradient(env.state) == pytest.approx([-1.0, 0.0])


def test_filter_keeps_the_example_safe_through_the_rta_wrapper() -> None:
    push = np.array([1.0], dtype=np.float32)
    bare = DoubleIntegratorEnv()
    bare.reset(options={"state": [0.0, 0.0]})
    # Pushing right without a filter leaves |p| ≤ 1 within 100 steps (p = 0.005·k²).
    reasons = []
    for _ in range(100):
        _, _, terminated, _, info = bare.step(push)
        reasons.append(info["termination_reason"])
        if terminated:
            break
    assert reasons[-1] == "unsafe"

    rta = BrakingSimplex(DoubleIntegratorDynamics(), limit=1.0)
    assert isinstance(rta, RTAFilter)
    env = RTAWrapper(DoubleIntegratorEnv(), rta)
    env.reset(options={"state": [0.0, 0.0]})
    interventions = 0
    for _ in range(100):
        _, _, terminated, truncated, info = env.step(push)
        assert not info["violation"]
        if info["rta"]["intervened"]:
            interventions += 1
            assert info["reward_components"][INTERVENTION_TERM] == -0.1
    assert (terminated, truncated, info["termination_reason"]) == (False, True, "timeout")
    assert interventions > 0
