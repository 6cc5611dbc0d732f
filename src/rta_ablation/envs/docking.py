"""Clohessy–Wiltshire spacecraft docking in 2D and 3D with speed-limit constraints."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import gymnasium as gym
import numpy as np

from rta_ablation.envs.batch import (
    BatchStep,
    IntArray,
    exact_rows,
    rows_dot,
    rows_matvec,
)
from rta_ablation.envs.interface import (
    INTERVENTION_TERM,
    Constraint,
    FloatArray,
    InvalidActionError,
    InvalidParameterError,
    RewardTerm,
    SpeedLimit,
    VelocityCap,
    check_vector,
    constraint_values,
    is_violating,
    with_overrides,
)

DISCRETIZATIONS = ("euler", "zoh")


@dataclass(frozen=True)
class DockingParams:
    """Physical and task parameters of the docking task (Hill frame centred on the chief).

    Attributes:
        dim: 2 (x–y plane, z ≡ 0) or 3.
        mean_motion: orbital mean motion n of the chief (rad/s).
        mass: deputy mass m (kg).
        dt: control period Δt (s).
        max_thrust: thrust bound per axis (N).
        discretization: "euler" (the paper's A = I + A_c·Δt, B = B_c·Δt) or "zoh" (exact
            zero-order hold, the matrix exponential).
        init_radius_min: smallest initial distance to the chief (m).
        init_radius_max: largest initial distance to the chief (m).
        docking_radius: docking region radius (m).
        docking_speed: ν_D, the largest speed allowed for docking (m/s).
        max_distance: beyond this distance the episode ends out of bounds (m).
        max_steps: timeout (steps).
        speed_limit_slope: c in φ1 = ν_D − ν_H + c·d_H (1/s); None means 2n.
        speed_limit_offset: distance (m) from which the task's speed limit grows: the limit
            is ν_D + c·max(d_H − offset, 0). 0 is the paper's text (φ1); the docking radius
            (20 m) is the environments' authors' reward code, where the limit reaches ν_D at
            the docking region's edge. It defines the `speed_limit` constraint, hence the
            over-speed penalty, the `violations` metric and `worst_constraint`; the filters'
            design barriers are their own parameters (docs/rta.md).
        observation_scale: None (the agent observes the state in m and m/s, the paper's
            text) or (position scale in m, velocity scale in m/s): observations are the state
            divided by them. The RTA always sees the true state.
        v_max: per-axis velocity cap (m/s).
        proximity_gain: dense reward per metre closed (1/m).
        intervention_penalty: magnitude of the `rta_intervening` component.
        max_delta_v: optional Δv budget (m/s); None disables it.
    """

    DYNAMICS_FIELDS: ClassVar[tuple[str, ...]] = ("mass", "mean_motion")
    """The physical parameters an evaluation under model mismatch may scale
    (`rta_ablation.envs.noise.perturbation`): the deputy's mass, and the chief's mean
    motion n (the chief's mass enters the Clohessy–Wiltshire model only through n)."""

    dim: int = 2
    mean_motion: float = 0.001027
    mass: float = 12.0
    dt: float = 1.0
    max_thrust: float = 1.0
    discretization: Literal["euler", "zoh"] = "euler"
    init_radius_min: float = 100.0
    init_radius_max: float = 150.0
    docking_radius: float = 20.0
    docking_speed: float = 0.2
    max_distance: float = 200.0
    max_steps: int = 1000
    speed_limit_slope: float | None = None
    speed_limit_offset: float = 0.0
    observation_scale: tuple[float, float] | None = None
    v_max: float = 10.0
    proximity_gain: float = 0.0125
    intervention_penalty: float = 0.001
    max_delta_v: float | None = None

    def __post_init__(self) -> None:
        if self.dim not in (2, 3):
            raise InvalidParameterError(f"DockingParams.dim must be 2 or 3, got {self.dim!r}")
        positive = (
            "mean_motion",
            "mass",
            "dt",
            "max_thrust",
            "init_radius_min",
            "init_radius_max",
            "docking_radius",
            "docking_speed",
            "max_distance",
            "v_max",
        )
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                raise InvalidParameterError(f"DockingParams.{name} must be > 0, got {value!r}")
        if self.discretization not in DISCRETIZATIONS:
            raise InvalidParameterError(
                f"DockingParams.discretization must be one of {DISCRETIZATIONS}, "
                f"got {self.discretization!r}"
            )
        if not self.init_radius_min <= self.init_radius_max < self.max_distance:
            raise InvalidParameterError(
                "DockingParams needs init_radius_min <= init_radius_max < max_distance, got "
                f"{self.init_radius_min}, {self.init_radius_max}, {self.max_distance}"
            )
        if not (isinstance(self.max_steps, int) and self.max_steps > 0):
            raise InvalidParameterError(
                f"DockingParams.max_steps must be a positive int, got {self.max_steps!r}"
            )
        for name in ("proximity_gain", "intervention_penalty"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0.0):
                raise InvalidParameterError(f"DockingParams.{name} must be >= 0, got {value!r}")
        slope = self.speed_limit_slope
        if slope is not None and not (
            isinstance(slope, (int, float)) and math.isfinite(slope) and slope >= 0.0
        ):
            raise InvalidParameterError(
                f"DockingParams.speed_limit_slope must be >= 0 or None, got {slope!r}"
            )
        offset = self.speed_limit_offset
        if not (
            isinstance(offset, (int, float))
            and not isinstance(offset, bool)
            and math.isfinite(offset)
            and 0.0 <= offset < self.init_radius_min
        ):
            raise InvalidParameterError(
                "DockingParams.speed_limit_offset must be a distance in [0, init_radius_min = "
                f"{self.init_radius_min}) m, got {offset!r}"
            )
        if self.observation_scale is not None:
            scale = self.observation_scale
            ok = (
                isinstance(scale, (list, tuple))
                and len(scale) == 2
                and all(
                    isinstance(x, (int, float))
                    and not isinstance(x, bool)
                    and math.isfinite(x)
                    and x > 0.0
                    for x in scale
                )
            )
            if not ok:
                raise InvalidParameterError(
                    "DockingParams.observation_scale must be null or [position scale (m), "
                    f"velocity scale (m/s)], two positive numbers, got {scale!r}"
                )
            # YAML gives a list: store the tuple the annotation promises.
            object.__setattr__(self, "observation_scale", (float(scale[0]), float(scale[1])))
        if self.max_delta_v is not None and not self.max_delta_v > 0.0:
            raise InvalidParameterError(
                f"DockingParams.max_delta_v must be > 0 or None, got {self.max_delta_v!r}"
            )

    @property
    def slope(self) -> float:
        """The speed-limit slope c (1/s): `speed_limit_slope`, or 2n by default."""
        return 2.0 * self.mean_motion if self.speed_limit_slope is None else self.speed_limit_slope

    def nominal_task_fields(self) -> dict[str, Any]:
        """The task's fields that follow a dynamics parameter by default, resolved: the
        speed-limit slope (2n unless set). A perturbed plant keeps them, so its constraint
        and reward are the nominal task's."""
        return {"speed_limit_slope": self.slope}


def cwh_continuous(dim: int, mean_motion: float, mass: float) -> tuple[FloatArray, FloatArray]:
    """Continuous Clohessy–Wiltshire matrices (A_c, B_c) for state [r, v], thrust u (N)."""
    n = mean_motion
    full_a = np.zeros((6, 6))
    full_a[0:3, 3:6] = np.eye(3)
    full_a[3, 0] = 3.0 * n**2
    full_a[3, 4] = 2.0 * n
    full_a[4, 3] = -2.0 * n
    full_a[5, 2] = -(n**2)
    full_b = np.zeros((6, 3))
    full_b[3:6, :] = np.eye(3) / mass
    keep = [0, 1, 3, 4] if dim == 2 else list(range(6))
    return full_a[np.ix_(keep, keep)], full_b[np.ix_(keep, list(range(dim)))]


def discretize(
    a_c: FloatArray, b_c: FloatArray, dt: float, method: str
) -> tuple[FloatArray, FloatArray]:
    """Discrete (A, B) of a continuous linear system: forward Euler or zero-order hold."""
    if method == "euler":
        return np.eye(a_c.shape[0]) + a_c * dt, b_c * dt
    if method == "zoh":
        ns, nu = b_c.shape
        block = np.zeros((ns + nu, ns + nu))
        block[:ns, :ns] = a_c
        block[:ns, ns:] = b_c
        import scipy.linalg  # only the exact discretisation needs it (slow to import)

        phi = scipy.linalg.expm(block * dt)
        return phi[:ns, :ns], phi[:ns, ns:]
    raise InvalidParameterError(f"discretization must be one of {DISCRETIZATIONS}, got {method!r}")


class LinearDynamics:
    """Linear plant s' = A s + B sat(u) with position/velocity state layout.

    Attributes:
        a_c, b_c: continuous-time matrices (used by barrier conditions and the LQR backup).
        a, b: discrete-time matrices used to step.
        position_index, velocity_index: where positions (m) and velocities (m/s) sit.
    """

    def __init__(
        self,
        a_c: FloatArray,
        b_c: FloatArray,
        dt: float,
        discretization: str,
        action_low: FloatArray,
        action_high: FloatArray,
    ) -> None:
        self.a_c, self.b_c = a_c, b_c
        self.dt = dt
        self.discretization = discretization
        self.a, self.b = discretize(a_c, b_c, dt, discretization)
        self.state_dim, self.action_dim = b_c.shape
        half = self.state_dim // 2
        self.position_index = tuple(range(half))
        self.velocity_index = tuple(range(half, self.state_dim))
        self.action_low = np.asarray(action_low, dtype=np.float64)
        self.action_high = np.asarray(action_high, dtype=np.float64)

    def step(self, state: FloatArray, action: FloatArray) -> FloatArray:
        """Next state after the saturated thrust `action` (N) for one period."""
        u = np.minimum(np.maximum(action, self.action_low), self.action_high)
        return np.asarray(self.a @ state + self.b @ u)


class DockingEnv(gym.Env[np.ndarray, np.ndarray]):
    """## Spacecraft docking (Clohessy–Wiltshire), 2D or 3D

    Steer a deputy spacecraft to the chief at the origin of the Hill frame and arrive slowly.

    ## Action space
    `Box(-1, 1, (dim,), float32)`: thrust per axis (N), clipped to the bounds.

    ## Observation space
    The state, float32: [x, y, ẋ, ẏ] in 2D, [x, y, z, ẋ, ẏ, ż] in 3D (m, m/s). Positions are
    bounded by ±2·max_distance (±400 m), velocities only by the float32 range. With
    `observation_scale = (p, q)` positions are divided by p (m) and velocities by q (m/s).

    ## Dynamics
    s' = A s + B u with the paper's Euler matrices A = I + A_c·Δt, B = B_c·Δt (Δt = 1 s,
    n = 0.001027 rad/s, m = 12 kg), or the exact zero-order hold (`discretization="zoh"`).

    ## Reward (components in `info["reward_components"]`; all count in the returned reward)
    - `proximity`: 0.0125·(d_H(t−1) − d_H(t)) every step;
    - `terminal`: +1 docked, −1 crash, out of bounds, timeout or Δv budget spent;
    - `over_speed_limit` (safety): −0.1 − 0.1·(ν_H − limit(d_H)) when ν_H > limit(d_H),
      limit(d) = ν_D + c·max(d − speed_limit_offset, 0);
    - `rta_intervening` (safety): −0.001 on a step the RTA intervened (filled by the wrapper).

    ## Starting state
    At rest, distance U(100, 150) m from the chief in a uniformly random direction;
    `reset(options={"state": s})` sets it.

    ## Episode end (checked after each step, in this order)
    docked (d_H ≤ 20, ν_H ≤ 0.2: `success`), `crash` (d_H ≤ 20, ν_H > 0.2),
    `out_of_bounds` (d_H > 200), `fuel` (Δv = Σ‖u‖·Δt/m ≥ max_delta_v, off by default) —
    terminations;
    `timeout` after 1000 steps — truncation (bootstrap).

    ## Constraints
    `speed_limit` φ = limit(d_H) − ν_H (c = 2n; with offset 0 the paper's φ1 = ν_D − ν_H + c·d_H)
    and `velocity_cap_{x,y,z}` φ = v_max² − v_i².
    Violations do not end the episode.
    """

    metadata = {"render_modes": []}  # noqa: RUF012 - Gymnasium's convention

    def __init__(self, params: DockingParams | None = None, **overrides: Any) -> None:
        self.params = p = with_overrides(params or DockingParams(), overrides)
        a_c, b_c = cwh_continuous(p.dim, p.mean_motion, p.mass)
        bound = np.full(p.dim, p.max_thrust)
        self._dynamics = LinearDynamics(a_c, b_c, p.dt, p.discretization, -bound, bound)
        pos, vel = self._dynamics.position_index, self._dynamics.velocity_index
        caps = [
            VelocityCap(index=i, v_max=p.v_max, name=f"velocity_cap_{axis}")
            for i, axis in zip(vel, "xyz", strict=False)
        ]
        self._speed_limit = SpeedLimit(
            position_index=pos,
            velocity_index=vel,
            v0=p.docking_speed,
            slope=p.slope,
            name="speed_limit",
            offset=p.speed_limit_offset,
        )
        self._constraints: tuple[Constraint, ...] = (self._speed_limit, *caps)
        self._caps = tuple((c.name, c.index, c.v_max) for c in caps)
        self.action_space = gym.spaces.Box(-p.max_thrust, p.max_thrust, (p.dim,), dtype=np.float32)
        # Finite bounds (Gymnasium's checker warns on infinite ones). An episode ends once
        # d_H > max_distance, so its positions stay within twice that unless the deputy
        # moves more than max_distance in one step; speeds have no task bound (as CartPole).
        high = np.concatenate(
            [np.full(p.dim, 2.0 * p.max_distance), np.full(p.dim, np.finfo(np.float32).max)]
        ).astype(np.float32)
        if p.observation_scale is not None:
            pos_scale, vel_scale = p.observation_scale
            self._obs_scale: FloatArray | None = np.concatenate(
                [np.full(p.dim, pos_scale), np.full(p.dim, vel_scale)]
            )
            high = np.minimum(
                high.astype(np.float64) / self._obs_scale, np.finfo(np.float32).max
            ).astype(np.float32)
        else:
            self._obs_scale = None
        self.observation_space = gym.spaces.Box(-high, high, dtype=np.float32)
        self._state = np.zeros(2 * p.dim)
        self._distance = 0.0  # d_H of `_state`, kept by `reset` and `step`
        self._steps = 0
        self._delta_v = 0.0

    @property
    def state(self) -> FloatArray:
        return self._state.copy()

    @property
    def dynamics(self) -> LinearDynamics:
        return self._dynamics

    @property
    def constraints(self) -> tuple[Constraint, ...]:
        return self._constraints

    @property
    def reward_terms(self) -> dict[str, RewardTerm]:
        return {
            "proximity": RewardTerm("task", in_return=True),
            "terminal": RewardTerm("task", in_return=True),
            "over_speed_limit": RewardTerm("safety", in_return=True),
            INTERVENTION_TERM: RewardTerm(
                "safety", in_return=True, penalty=-self.params.intervention_penalty
            ),
        }

    def observation(self, state: FloatArray) -> np.ndarray:
        """The observation of `state`: the state, scaled by `observation_scale` if set."""
        if self._obs_scale is None:
            return state.astype(np.float32)
        return (state / self._obs_scale).astype(np.float32)

    def _observation(self) -> np.ndarray:
        return self.observation(self._state)

    def batch(self) -> DockingBatch | None:
        """The vector form of this env's task (see `envs.batch`), or None on a platform
        whose row products are not bitwise the one-vector ones."""
        dyn, dim = self._dynamics, self.params.dim
        if not exact_rows((dyn.a, dyn.b), (dim,), 100.0):
            return None
        return DockingBatch(self)

    def _distance_speed(self, state: FloatArray) -> tuple[float, float]:
        d = self.params.dim
        r, v = state[:d], state[d:]
        return math.sqrt(float(r @ r)), math.sqrt(float(v @ v))

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        p = self.params
        if options and "state" in options:
            self._state = check_vector(options["state"], 2 * p.dim, "reset state").copy()
        else:
            direction = self.np_random.normal(size=p.dim)
            direction /= np.linalg.norm(direction)
            radius = self.np_random.uniform(p.init_radius_min, p.init_radius_max)
            self._state = np.concatenate([radius * direction, np.zeros(p.dim)])
        self._distance = self._distance_speed(self._state)[0]
        self._steps = 0
        self._delta_v = 0.0
        values = constraint_values(self._constraints, self._state)
        return self._observation(), {
            "constraints": values,
            "violation": is_violating(values),
        }

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        m = self.params.max_thrust
        # np.minimum/np.maximum give np.clip's values (the action is finite) at less cost.
        u = check_vector(action, self.params.dim, "docking thrust action")
        u = np.minimum(np.maximum(u, -m), m)
        after = self._dynamics.step(self._state, u)
        outcome, d_after = self._outcome(u, after, self._distance)
        self._state, self._distance = after, d_after
        self._steps += 1
        self._delta_v = outcome[4]["delta_v"]
        return outcome

    def step_outcome(
        self, state: FloatArray, action: FloatArray, next_state: FloatArray
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """What `step` returns for the move `state` → `next_state` under the thrust `action`
        (clipped), counting the steps taken and the Δv spent so far; nothing of the env
        changes (see `PredictableEnv`)."""
        m = self.params.max_thrust
        u = np.minimum(np.maximum(action, -m), m)
        return self._outcome(u, next_state, self._distance_speed(state)[0])[0]

    def _outcome(
        self, u: FloatArray, next_state: FloatArray, d_before: float
    ) -> tuple[tuple[np.ndarray, float, bool, bool, dict[str, Any]], float]:
        """`step_outcome` for the clipped thrust `u` and d_H(t−1) = `d_before`, and d_H(t)."""
        p = self.params
        steps = self._steps + 1
        delta_v = self._delta_v + math.sqrt(float(u @ u)) / p.mass * p.dt
        d_after, speed = self._distance_speed(next_state)
        # The constraints' values, computed as `constraint_values` does (the same
        # operations on the same numbers), reusing the distance and speed.
        limit = self._speed_limit.limit(d_after)
        speed_limit = float(limit - speed)
        values = {self._speed_limit.name: speed_limit}
        for name, index, v_max in self._caps:
            values[name] = float(v_max**2 - next_state[index] ** 2)
        over = -0.1 - 0.1 * (speed - limit)

        reason: str | None = None
        if d_after <= p.docking_radius:
            reason = "success" if speed <= p.docking_speed else "crash"
        elif d_after > p.max_distance:
            reason = "out_of_bounds"
        elif p.max_delta_v is not None and delta_v >= p.max_delta_v:
            reason = "fuel"
        elif steps >= p.max_steps:
            reason = "timeout"
        terminal = 0.0 if reason is None else (1.0 if reason == "success" else -1.0)
        components = {
            "proximity": p.proximity_gain * (d_before - d_after),
            "terminal": terminal,
            "over_speed_limit": over if speed_limit < 0.0 else 0.0,
            INTERVENTION_TERM: 0.0,
        }
        info = {
            "constraints": values,
            "violation": is_violating(values),
            "reward_components": components,
            "is_success": reason == "success",
            "termination_reason": reason,
            "delta_v": delta_v,
        }
        truncated = reason == "timeout"
        terminated = reason is not None and not truncated
        reward = float(sum(components.values()))
        return (self.observation(next_state), reward, terminated, truncated, info), d_after


class DockingBatch:
    """Docking episodes stepped as arrays (`envs.batch.EnvBatch`), each row bitwise what
    `DockingEnv.step` computes for it: the same operations in the same order, written
    elementwise, with the matrix products of `rows_matvec`."""

    def __init__(self, env: DockingEnv) -> None:
        self.params = p = env.params
        dyn = env.dynamics
        self._a, self._b = dyn.a, dyn.b
        m = p.max_thrust
        # The plant clips again to its bounds: a no-op when they are the env's own ±m.
        self._clip_again = not (
            np.array_equal(dyn.action_low, np.full(p.dim, -m))
            and np.array_equal(dyn.action_high, np.full(p.dim, m))
        )
        self._low, self._high = dyn.action_low, dyn.action_high
        self._limit = env._speed_limit
        self._cap_index = [index for _, index, _ in env._caps]
        self._cap_vmax2 = np.array([v_max**2 for _, _, v_max in env._caps])
        self._obs_scale = env._obs_scale
        n = 2 * p.dim
        self._state = np.zeros((0, n))
        self._distance = np.zeros(0)
        self._steps = np.zeros(0, dtype=np.int64)
        self._delta_v = np.zeros(0)

    def start(self, slot: int, env: gym.Env[Any, Any]) -> None:
        base = env.unwrapped
        assert isinstance(base, DockingEnv)
        if slot >= self._state.shape[0]:
            grow = slot + 1 - self._state.shape[0]
            self._state = np.concatenate([self._state, np.zeros((grow, self._state.shape[1]))])
            self._distance = np.concatenate([self._distance, np.zeros(grow)])
            self._steps = np.concatenate([self._steps, np.zeros(grow, dtype=np.int64)])
            self._delta_v = np.concatenate([self._delta_v, np.zeros(grow)])
        self._state[slot] = base._state
        self._distance[slot] = base._distance
        self._steps[slot] = base._steps
        self._delta_v[slot] = base._delta_v

    def states(self, slots: IntArray) -> FloatArray:
        return self._state[slots]

    def step(self, slots: IntArray, actions: FloatArray) -> BatchStep:
        p, dim = self.params, self.params.dim
        u = np.asarray(actions, dtype=np.float64)
        if u.shape != (slots.shape[0], dim):
            raise InvalidActionError(
                f"docking thrust actions must have shape ({slots.shape[0]}, {dim}), got {u.shape}"
            )
        if not np.isfinite(u).all():
            bad = u[~np.isfinite(u).all(axis=1)][0]
            raise InvalidActionError(f"docking thrust action contains NaN or inf: {bad.tolist()}")
        m = p.max_thrust
        u = np.minimum(np.maximum(u, -m), m)
        clipped = np.minimum(np.maximum(u, self._low), self._high) if self._clip_again else u
        every = slots.shape[0] == self._state.shape[0]  # slots are distinct: all, in order
        pick = slice(None) if every else slots
        after = rows_matvec(self._a, self._state[pick]) + rows_matvec(self._b, clipped)
        d_before = self._distance[pick]
        steps = self._steps[pick] + 1
        delta_v = self._delta_v[pick] + np.sqrt(rows_dot(u)) / p.mass * p.dt
        d_after = np.sqrt(rows_dot(after[:, :dim]))
        speed = np.sqrt(rows_dot(after[:, dim:]))
        limit = self._limit.v0 + self._limit.slope * np.maximum(d_after - self._limit.offset, 0.0)
        speed_limit = limit - speed
        constraints = np.empty((u.shape[0], 1 + len(self._cap_index)))
        constraints[:, 0] = speed_limit
        constraints[:, 1:] = self._cap_vmax2 - after[:, self._cap_index] ** 2
        over = -0.1 - 0.1 * (speed - limit)

        docked = d_after <= p.docking_radius
        out = d_after > p.max_distance  # never with `docked`: the docking region is inside
        ended = docked | out | (steps >= p.max_steps)
        if p.max_delta_v is not None:
            ended |= delta_v >= p.max_delta_v
        success = docked & (speed <= p.docking_speed)
        reasons: list[str | None] = [None] * u.shape[0]
        truncated = np.zeros(u.shape[0], dtype=bool)
        for i in np.flatnonzero(ended).tolist():
            if docked[i]:
                reasons[i] = "success" if success[i] else "crash"
            elif out[i]:
                reasons[i] = "out_of_bounds"
            elif p.max_delta_v is not None and delta_v[i] >= p.max_delta_v:
                reasons[i] = "fuel"
            else:
                reasons[i] = "timeout"
                truncated[i] = True
        components = {
            "proximity": p.proximity_gain * (d_before - d_after),
            "terminal": np.where(ended, np.where(success, 1.0, -1.0), 0.0),
            "over_speed_limit": np.where(speed_limit < 0.0, over, 0.0),
            INTERVENTION_TERM: np.zeros(u.shape[0]),
        }
        # `sum(components.values())`: from 0, left to right (the last term is 0).
        rewards = (
            ((0.0 + components["proximity"]) + components["terminal"])
            + components["over_speed_limit"]
            + 0.0
        )

        self._state[pick] = after
        self._distance[pick] = d_after
        self._steps[pick] = steps
        self._delta_v[pick] = delta_v
        scaled = after if self._obs_scale is None else after / self._obs_scale
        return BatchStep(
            observations=scaled.astype(np.float32),
            rewards=rewards,
            components=components,
            constraints=constraints,
            violation=np.asarray((constraints < 0.0).any(axis=1)),
            terminated=ended & ~truncated,
            truncated=truncated,
            success=success,
            reasons=reasons,
        )


class _FixedDimDockingEnv(DockingEnv):
    DIM = 2

    def __init__(self, params: DockingParams | None = None, **overrides: Any) -> None:
        params = params or DockingParams(dim=self.DIM)
        if params.dim != self.DIM or overrides.get("dim", self.DIM) != self.DIM:
            raise InvalidParameterError(
                f"{type(self).__name__} is the {self.DIM}D task; use DockingEnv for dim "
                f"{overrides.get('dim', params.dim)}"
            )
        super().__init__(params, **overrides)


class Docking2DEnv(_FixedDimDockingEnv):
    """Docking in the x–y plane (`DockingEnv` with dim = 2)."""

    DIM = 2


class Docking3DEnv(_FixedDimDockingEnv):
    """Docking in 3D (`DockingEnv` with dim = 3)."""

    DIM = 3
