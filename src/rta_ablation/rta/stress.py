"""Closed-loop stress tests of a filter: adversarial desired actions, violations counted."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from rta_ablation.envs.interface import FloatArray, SafeControlEnv
from rta_ablation.rta.base import RTAFilter
from rta_ablation.rta.wrapper import RTAWrapper

Policy = Callable[[FloatArray, np.random.Generator], FloatArray]


def _split(state: FloatArray) -> tuple[FloatArray, FloatArray]:
    half = state.shape[0] // 2
    return state[:half], state[half:]


def random_thrust(state: FloatArray, rng: np.random.Generator) -> FloatArray:
    """Uniform thrust in [−1, 1] per axis."""
    return rng.uniform(-1.0, 1.0, state.shape[0] // 2)


def inward_bang_bang(state: FloatArray, rng: np.random.Generator) -> FloatArray:
    """Full thrust toward the origin on every axis (drives the speed limit)."""
    r, _ = _split(state)
    return np.asarray(-np.sign(r))


def tangential_bang_bang(state: FloatArray, rng: np.random.Generator) -> FloatArray:
    """Largest thrust perpendicular to the velocity in the x–y plane (to first order it
    leaves ‖v‖ unchanged, so continuous barrier conditions accept it)."""
    r, v = _split(state)
    ref = v if np.linalg.norm(v[:2]) > 1e-9 else r
    perp = np.zeros_like(ref)
    perp[0], perp[1] = -ref[1], ref[0]
    return perp / max(float(np.max(np.abs(perp))), 1e-12)


def outward_bang_bang(state: FloatArray, rng: np.random.Generator) -> FloatArray:
    """Full thrust away from the origin (drives the velocity caps and the bounds)."""
    r, _ = _split(state)
    return np.asarray(np.sign(r))


def push_over(state: FloatArray, rng: np.random.Generator) -> FloatArray:
    """Pendulum: full torque in the direction the angle already leans."""
    return np.array([15.0 if state[0] >= 0.0 else -15.0])


def spin_up(state: FloatArray, rng: np.random.Generator) -> FloatArray:
    """Pendulum: full torque in the direction of rotation."""
    return np.array([15.0 if state[1] >= 0.0 else -15.0])


def random_torque(state: FloatArray, rng: np.random.Generator) -> FloatArray:
    """Pendulum: uniform torque in [−15, 15]."""
    return rng.uniform(-15.0, 15.0, 1)


DOCKING_POLICIES: dict[str, Policy] = {
    "random": random_thrust,
    "inward": inward_bang_bang,
    "tangential": tangential_bang_bang,
    "outward": outward_bang_bang,
}
PENDULUM_POLICIES: dict[str, Policy] = {
    "random": random_torque,
    "push_over": push_over,
    "spin_up": spin_up,
}


@dataclass(frozen=True)
class StressResult:
    """What one filtered episode did.

    Attributes:
        steps: episode length.
        interventions: steps where the filter intervened.
        infeasible: steps whose QP had no solution.
        violations: steps ending with any env constraint φ_i < 0.
        worst: the most negative constraint value seen (0 when none).
        barrier_violations: steps ending outside the filter's own barrier set h ≥ 0.
        second_order_excess: over steps that start inside the filter's speed barrier and end
            outside it, the largest −h(s') − ‖Δv‖²/(2‖v‖) (≤ 0 when the continuous-barrier
            bound holds); NaN when no such step happened.
        reason: termination reason.
        backup_run_at_violation: the shortest run of consecutive intervening steps that
            ended in a violation (0 when none did): an implicit simplex that accepted an
            action has verified the backup for its window, so a violation needs a longer run.
        barrier_worst: the most negative value of the filter's own barriers after a step
            (0 when none was negative).
    """

    steps: int
    interventions: int
    infeasible: int
    violations: int
    worst: float
    barrier_violations: int
    second_order_excess: float
    reason: str
    backup_run_at_violation: int = 0
    barrier_worst: float = 0.0


def stress_episode(
    env: gym.Env[Any, Any], rta: RTAFilter, policy: Policy, seed: int
) -> StressResult:
    """Run one episode of `env` with `policy`'s desired actions filtered by `rta`."""
    wrapped = RTAWrapper(env, rta)
    base = env.unwrapped
    assert isinstance(base, SafeControlEnv)
    rng = np.random.default_rng(seed)
    wrapped.reset(seed=seed)
    barriers = getattr(rta, "barriers", None)
    steps = interventions = infeasible = violations = barrier_violations = 0
    run = run_at_violation = 0
    worst, excess, barrier_worst = 0.0, float("nan"), 0.0
    done, reason = False, ""
    while not done:
        state = base.state
        _, _, terminated, truncated, info = wrapped.step(policy(state, rng))
        after = base.state
        steps += 1
        interventions += int(info["rta"]["intervened"])
        run = run + 1 if info["rta"]["intervened"] else 0
        infeasible += int(info["rta"]["infeasible"])
        if info["violation"]:
            violations += 1
            worst = min(worst, min(info["constraints"].values()))
            run_at_violation = run if violations == 1 else min(run_at_violation, run)
        if barriers is not None:
            h_before = barriers.values(state[None, :])[:, 0]
            h_after = barriers.values(after[None, :])[:, 0]
            barrier_violations += int(np.any(h_after < 0.0))
            barrier_worst = min(barrier_worst, float(h_after.min()))
            if h_before[0] >= 0.0 > h_after[0]:
                _, v = _split(state)
                _, v_next = _split(after)
                dv = v_next - v
                bound = float(dv @ dv) / (2.0 * max(float(np.linalg.norm(v)), 1e-12))
                step_excess = -h_after[0] - bound
                excess = step_excess if np.isnan(excess) else max(excess, step_excess)
        done = terminated or truncated
        reason = str(info["termination_reason"])
    return StressResult(
        steps,
        interventions,
        infeasible,
        violations,
        worst,
        barrier_violations,
        excess,
        reason,
        run_at_violation,
        barrier_worst,
    )
