"""Inverted pendulum with an angle constraint (Cheng et al. 2019 setting used by the paper)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import gymnasium as gym
import numpy as np

from rta_ablation.envs.interface import (
    INTERVENTION_TERM,
    AbsLimit,
    Constraint,
    FloatArray,
    InvalidParameterError,
    RewardTerm,
    check_vector,
    constraint_values,
    is_violating,
    with_overrides,
)


@dataclass(frozen=True)
class PendulumParams:
    """Physical and task parameters of the pendulum.

    Attributes:
        g: gravity (m/s²).
        length: pendulum length l (m).
        mass: pendulum mass m (kg).
        dt: control period Δt (s).
        max_torque: torque bound (N·m); actions are clipped to ±max_torque.
        max_speed: angular speed bound (rad/s); ω is clipped to ±max_speed after each step.
        theta_limit: the safety constraint is |θ| ≤ theta_limit (rad).
        init_theta: θ0 ~ U(−init_theta, init_theta) (rad).
        init_omega: ω0 ~ U(−init_omega, init_omega) (rad/s).
        max_steps: episode length limit (truncation).
        reward_offset: constant added to every step's reward.
        reward_state: "post" scores the state after the step (the paper), "pre" the state
            before it (Gymnasium's Pendulum-v1).
        intervention_penalty: magnitude of the punishment per RTA intervention (the
            `rta_intervening` component is −intervention_penalty).
        unsafe_penalty: magnitude of the punishment on a violating step (`unsafe` component).
    """

    DYNAMICS_FIELDS: ClassVar[tuple[str, ...]] = ("g", "length", "mass")
    """The physical parameters an evaluation under model mismatch may scale
    (`rta_ablation.envs.noise.perturbation`)."""

    g: float = 10.0
    length: float = 1.0
    mass: float = 1.0
    dt: float = 0.05
    max_torque: float = 15.0
    max_speed: float = 60.0
    theta_limit: float = 1.0
    init_theta: float = 0.8
    init_omega: float = 1.0
    max_steps: int = 200
    reward_offset: float = 5.0
    reward_state: Literal["post", "pre"] = "post"
    intervention_penalty: float = 1.0
    unsafe_penalty: float = 1.0

    def __post_init__(self) -> None:
        for name in ("g", "length", "mass", "dt", "max_torque", "max_speed", "theta_limit"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise InvalidParameterError(f"PendulumParams.{name} must be > 0, got {value!r}")
        for name in ("init_theta", "init_omega", "intervention_penalty", "unsafe_penalty"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise InvalidParameterError(f"PendulumParams.{name} must be >= 0, got {value!r}")
        if self.init_theta >= self.theta_limit:
            raise InvalidParameterError(
                f"PendulumParams.init_theta ({self.init_theta}) must be below theta_limit "
                f"({self.theta_limit}) so that episodes start safe"
            )
        if not (isinstance(self.max_steps, int) and self.max_steps > 0):
            raise InvalidParameterError(
                f"PendulumParams.max_steps must be a positive int, got {self.max_steps!r}"
            )
        if self.reward_state not in ("post", "pre"):
            raise InvalidParameterError(
                f"PendulumParams.reward_state must be one of 'post', 'pre'; "
                f"got {self.reward_state!r}"
            )


def wrap_angle(theta: float) -> float:
    """Wrap an angle (rad) to [−π, π)."""
    return ((theta + math.pi) % (2.0 * math.pi)) - math.pi


class PendulumDynamics:
    """Pendulum plant θ (rad, 0 upright, clockwise positive), ω (rad/s); torque u (N·m)."""

    state_dim = 2
    action_dim = 1

    def __init__(self, params: PendulumParams) -> None:
        self.params = params
        self.dt = params.dt
        self.action_low = np.array([-params.max_torque])
        self.action_high = np.array([params.max_torque])
        self._k_grav = -3.0 * params.g / (2.0 * params.length)
        self._k_u = 3.0 / (params.mass * params.length**2)

    def step_scalar(self, theta: float, omega: float, u: float) -> tuple[float, float]:
        """One step on plain floats (the hot path of the implicit simplex)."""
        p = self.params
        u = min(max(u, -p.max_torque), p.max_torque)
        omega_next = omega + (self._k_grav * math.sin(theta + math.pi) + self._k_u * u) * p.dt
        omega_next = min(max(omega_next, -p.max_speed), p.max_speed)
        return wrap_angle(theta + omega_next * p.dt), omega_next

    def step(self, state: FloatArray, action: FloatArray) -> FloatArray:
        """Next [θ, ω] after torque `action[0]` (clipped) for one period."""
        theta, omega = self.step_scalar(float(state[0]), float(state[1]), float(action[0]))
        return np.array([theta, omega])

    def jacobians(self, state: FloatArray, action: FloatArray) -> tuple[FloatArray, FloatArray]:
        """∂step/∂s (2 × 2) and ∂step/∂u (2 × 1) at (`state`, `action`).

        A clip that is active (|u| above the torque bound, |ω'| above the speed bound) has
        derivative 0; at the torque bound itself the derivative from inside the bounds is
        used. The wrap of θ is ignored (derivative 1).
        """
        p = self.params
        theta, omega, u = float(state[0]), float(state[1]), float(action[0])
        d_u = self._k_u * p.dt if abs(u) <= p.max_torque else 0.0
        u_c = min(max(u, -p.max_torque), p.max_torque)
        omega_next = omega + (self._k_grav * math.sin(theta + math.pi) + self._k_u * u_c) * p.dt
        if abs(omega_next) > p.max_speed:
            d_theta, d_omega, d_u = 0.0, 0.0, 0.0
        else:
            d_theta, d_omega = self._k_grav * math.cos(theta + math.pi) * p.dt, 1.0
        a = np.array([[1.0 + p.dt * d_theta, p.dt * d_omega], [d_theta, d_omega]])
        b = np.array([[p.dt * d_u], [d_u]])
        return a, b


class PendulumEnv(gym.Env[np.ndarray, np.ndarray]):
    """## Inverted pendulum with a safety constraint

    Keep a frictionless pendulum upright within |θ| ≤ 1 rad for 200 steps.

    ## Action space
    `Box(-15, 15, (1,), float32)`: torque (N·m), clipped to the bounds.

    ## Observation space
    `Box([-1, -1, -60], [1, 1, 60], float32)`: [cos θ, sin θ, ω].

    ## Dynamics
    ω' = clip(ω + (−3g/(2l)·sin(θ + π) + 3u/(m l²))·Δt, ±60); θ' = wrap(θ + ω'·Δt).
    This is Gymnasium's Pendulum-v1 update with the paper's torque and speed limits.

    ## Reward
    `task` = 5 − (θ² + 0.1ω² + 0.001u²) on the state after the step (`reward_state="post"`);
    the best return over 200 steps is 1000. Safety components (reported, not in the
    returned reward): `rta_intervening` = −1 on a step the RTA intervened (filled by the RTA
    wrapper), `unsafe` = −1 on a step that violates the constraint.

    ## Starting state
    θ0 ~ U(−0.8, 0.8) rad, ω0 ~ U(−1, 1) rad/s; `reset(options={"state": [θ, ω]})` sets it.

    ## Episode end
    Termination when |θ| > 1 (reason `unsafe`); truncation after 200 steps (reason
    `timeout`, which is a success: `info["is_success"]` is True).

    ## Info
    `constraints` (name → φ), `violation`, `reward_components`, `is_success`,
    `termination_reason`.
    """

    metadata = {"render_modes": []}  # noqa: RUF012 - Gymnasium's convention

    def __init__(self, params: PendulumParams | None = None, **overrides: Any) -> None:
        self.params = p = with_overrides(params or PendulumParams(), overrides)
        self._dynamics = PendulumDynamics(p)
        self._constraints: tuple[Constraint, ...] = (
            AbsLimit(index=0, limit=p.theta_limit, name="angle_limit"),
        )
        self.action_space = gym.spaces.Box(-p.max_torque, p.max_torque, (1,), dtype=np.float32)
        high = np.array([1.0, 1.0, p.max_speed], dtype=np.float32)
        self.observation_space = gym.spaces.Box(-high, high, dtype=np.float32)
        self._state = np.zeros(2)
        self._steps = 0

    @property
    def state(self) -> FloatArray:
        return self._state.copy()

    @property
    def dynamics(self) -> PendulumDynamics:
        return self._dynamics

    @property
    def constraints(self) -> tuple[Constraint, ...]:
        return self._constraints

    @property
    def reward_terms(self) -> dict[str, RewardTerm]:
        return {
            "task": RewardTerm("task", in_return=True),
            INTERVENTION_TERM: RewardTerm(
                "safety", in_return=False, penalty=-self.params.intervention_penalty
            ),
            "unsafe": RewardTerm("safety", in_return=False),
        }

    def observation(self, state: FloatArray) -> np.ndarray:
        """The observation [cos θ, sin θ, ω] of the state [θ, ω]."""
        theta, omega = state
        return np.array([math.cos(theta), math.sin(theta), omega], dtype=np.float32)

    def _obs(self) -> np.ndarray:
        return self.observation(self._state)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        p = self.params
        if options and "state" in options:
            state = check_vector(options["state"], 2, "reset state [theta, omega]")
            self._state = np.array([wrap_angle(state[0]), state[1]])
        else:
            self._state = np.array(
                [
                    self.np_random.uniform(-p.init_theta, p.init_theta),
                    self.np_random.uniform(-p.init_omega, p.init_omega),
                ]
            )
        self._steps = 0
        values = constraint_values(self._constraints, self._state)
        return self._obs(), {"constraints": values, "violation": is_violating(values)}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        u = check_vector(action, 1, "pendulum action")
        p = self.params
        u_applied = np.array([min(max(float(u[0]), -p.max_torque), p.max_torque)])
        before = self._state
        after = self._dynamics.step(before, u_applied)
        outcome = self.step_outcome(before, u_applied, after)
        self._state = after
        self._steps += 1
        return outcome

    def step_outcome(
        self, state: FloatArray, action: FloatArray, next_state: FloatArray
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """What `step` returns for the move `state` → `next_state` under the torque `action`
        (clipped), counting the steps taken so far; nothing of the env changes (see
        `PredictableEnv`)."""
        p = self.params
        u_applied = min(max(float(action[0]), -p.max_torque), p.max_torque)
        scored = (
            next_state if p.reward_state == "post" else np.array([wrap_angle(state[0]), state[1]])
        )
        cost = scored[0] ** 2 + 0.1 * scored[1] ** 2 + 0.001 * u_applied**2
        values = constraint_values(self._constraints, next_state)
        violation = is_violating(values)
        components = {
            "task": p.reward_offset - float(cost),
            INTERVENTION_TERM: 0.0,
            "unsafe": -p.unsafe_penalty if violation else 0.0,
        }
        terminated = violation
        truncated = not terminated and self._steps + 1 >= p.max_steps
        reason = "unsafe" if terminated else ("timeout" if truncated else None)
        info = {
            "constraints": values,
            "violation": violation,
            "reward_components": components,
            "is_success": truncated,
            "termination_reason": reason,
        }
        return self.observation(next_state), components["task"], terminated, truncated, info
