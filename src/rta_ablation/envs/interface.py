"""The RTA-facing interface shared by the study's envs: dynamics, constraints, reward terms."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal, Protocol, TypeVar, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from rta_ablation.errors import UserError

FloatArray = NDArray[np.float64]

TERMINATION_REASONS = ("success", "crash", "out_of_bounds", "timeout", "unsafe", "fuel")
"""Every value `info["termination_reason"]` can take when an episode ends (else None)."""


class InvalidParameterError(UserError, ValueError):
    """A physical or configuration parameter is outside its valid range."""


class InvalidActionError(UserError, ValueError):
    """An action or state has the wrong shape or contains NaN/inf."""


class MissingInterfaceError(UserError, TypeError):
    """An env lacks members of the RTA interface (`SafeControlEnv`) an RTA or a run needs."""


P = TypeVar("P")


def with_overrides(params: P, overrides: Mapping[str, Any]) -> P:
    """Return a copy of the dataclass `params` with `overrides`; unknown names are errors."""
    if not overrides:
        return params
    fields = {f.name for f in dataclasses.fields(params)}  # type: ignore[arg-type]
    unknown = sorted(set(overrides) - fields)
    if unknown:
        raise InvalidParameterError(
            f"unknown {type(params).__name__} field(s) {unknown}; valid: {sorted(fields)}"
        )
    return dataclasses.replace(params, **overrides)  # type: ignore[type-var]


def check_vector(value: object, size: int, what: str) -> FloatArray:
    """Return `value` as a finite float64 vector of length `size`, or raise InvalidActionError."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (size,):
        raise InvalidActionError(f"{what} must have shape ({size},), got shape {arr.shape}")
    # A dot product is the cheapest finiteness screen (NaN and inf propagate; an overflow to
    # inf only triggers the exact check): envs call this on every step.
    if not math.isfinite(float(arr @ arr)) and not np.isfinite(arr).all():
        raise InvalidActionError(f"{what} contains NaN or inf: {arr.tolist()}")
    return arr


@runtime_checkable
class Dynamics(Protocol):
    """Discrete-time plant model `s' = step(s, u)`, shared by an env and its RTA filters.

    `step` saturates the action to [action_low, action_high] exactly as the actuator does.
    """

    state_dim: int
    action_dim: int
    dt: float
    action_low: FloatArray
    action_high: FloatArray

    def step(self, state: FloatArray, action: FloatArray) -> FloatArray:
        """Next state after applying `action` for one period from `state`."""
        ...


@runtime_checkable
class Constraint(Protocol):
    """A safety constraint φ(s) ≥ 0; `gradient` is ∂φ/∂s (needed by ASIF filters)."""

    # A read-only member, so that frozen dataclasses satisfy the protocol.
    @property
    def name(self) -> str:
        """The constraint's name, the key of its value in `info["constraints"]`."""
        ...

    def __call__(self, state: FloatArray) -> float:
        """Value of φ at `state` (non-negative when satisfied)."""
        ...

    def gradient(self, state: FloatArray) -> FloatArray:
        """Gradient of φ with respect to the state at `state`."""
        ...


@runtime_checkable
class SafeControlEnv(Protocol):
    """What an RTA wrapper needs from an env; see docs/interface.md for a worked example."""

    @property
    def state(self) -> FloatArray:
        """The true plant state (a float64 copy)."""
        ...

    @property
    def dynamics(self) -> Dynamics:
        """The plant model used by the env itself."""
        ...

    @property
    def constraints(self) -> Sequence[Constraint]:
        """The admissible-set constraints φ_i."""
        ...

    @property
    def reward_terms(self) -> Mapping[str, RewardTerm]:
        """Every reward component the env reports in `info["reward_components"]`."""
        ...


StepReturn = tuple[Any, float, bool, bool, dict[str, Any]]
"""What `gymnasium.Env.step` returns: observation, reward, terminated, truncated, info."""


@runtime_checkable
class PredictableEnv(Protocol):
    """An env that can report the outcome of a transition it did not take (optional).

    The `nsa` training configuration needs it: the RTA wrapper scores the state a filter
    predicts for the agent's desired action with the env's own observation, reward and
    termination rules. The study's envs compute their `step` with this method, so an outcome
    of a predicted transition is exactly what `step` reports for the same transition.
    """

    def step_outcome(
        self, state: FloatArray, action: FloatArray, next_state: FloatArray
    ) -> StepReturn:
        """What `step` would return for a move from `state` to `next_state` under `action`.

        The episode's counters (steps taken, resources spent) are the env's current ones,
        i.e. those before the step; nothing of the env changes.
        """
        ...


def protocol_members(protocol: type) -> tuple[str, ...]:
    """The members a Protocol class declares: its annotated attributes, then its methods and
    properties, in the order they are written."""
    annotated = tuple(getattr(protocol, "__annotations__", {}))
    defined = tuple(n for n in vars(protocol) if not n.startswith("_") and n not in annotated)
    return annotated + defined


def missing_members(obj: object, protocol: type) -> list[str]:
    """The members of `protocol` that `obj` does not have."""
    return [name for name in protocol_members(protocol) if not hasattr(obj, name)]


def as_safe_env(env: object) -> SafeControlEnv:
    """The env under any wrappers (`env.unwrapped`), checked to expose the RTA interface.

    Raises:
        MissingInterfaceError: naming every missing member of `SafeControlEnv`, and of the
            `Dynamics` its `dynamics` must be.
    """
    base: Any = getattr(env, "unwrapped", env)
    missing = missing_members(base, SafeControlEnv)
    if "dynamics" not in missing:
        missing += [f"dynamics.{m}" for m in missing_members(base.dynamics, Dynamics)]
    if missing:
        raise MissingInterfaceError(
            f"{type(base).__name__} does not expose the RTA interface: it lacks "
            f"{', '.join(missing)} (see docs/interface.md)"
        )
    assert isinstance(base, SafeControlEnv)
    return base


@dataclass(frozen=True)
class RewardTerm:
    """How one reward component is used.

    Attributes:
        kind: "task" components are always learnt from; "safety" components only in the
            configurations that punish them.
        in_return: whether the component counts in the episode return the env reports
            (the evaluation return).
        penalty: for event components filled outside the env (`rta_intervening`), the value
            added on a step where the event happens (negative for a punishment).
    """

    kind: Literal["task", "safety"]
    in_return: bool
    penalty: float = 0.0


INTERVENTION_TERM = "rta_intervening"
"""Reward component filled by the RTA wrapper on steps where the filter intervened."""


def constraint_values(constraints: Sequence[Constraint], state: FloatArray) -> dict[str, float]:
    """Map each constraint's name to its value at `state`."""
    return {c.name: float(c(state)) for c in constraints}


def is_violating(values: Mapping[str, float]) -> bool:
    """True when any constraint value is negative."""
    return any(v < 0.0 for v in values.values())


@dataclass(frozen=True)
class SpeedLimit:
    """Distance-dependent speed limit φ = v0 + slope·max(‖r‖ − offset, 0) − ‖v‖ (m/s).

    Attributes:
        position_index: indices of the position components (m) in the state.
        velocity_index: indices of the velocity components (m/s) in the state.
        v0: allowed speed within `offset` of the origin (m/s).
        slope: allowed speed gained per metre of distance beyond `offset` (1/s).
        name: constraint name.
        offset: distance (m) from which the limit starts to grow; 0 is the paper's
            φ1 = v0 + slope·‖r‖ − ‖v‖.
    """

    position_index: tuple[int, ...]
    velocity_index: tuple[int, ...]
    v0: float
    slope: float
    name: str = "speed_limit"
    offset: float = 0.0

    def limit(self, distance: float) -> float:
        """The allowed speed (m/s) at `distance` (m) from the origin."""
        return self.v0 + self.slope * max(distance - self.offset, 0.0)

    def __call__(self, state: FloatArray) -> float:
        r = state[self.position_index[0] : self.position_index[-1] + 1]
        v = state[self.velocity_index[0] : self.velocity_index[-1] + 1]
        if r.shape[0] != len(self.position_index) or v.shape[0] != len(self.velocity_index):
            r, v = state[list(self.position_index)], state[list(self.velocity_index)]
        return float(self.limit(math.sqrt(float(r @ r))) - math.sqrt(float(v @ v)))

    def gradient(self, state: FloatArray) -> FloatArray:
        g = np.zeros_like(state, dtype=np.float64)
        r = state[list(self.position_index)]
        v = state[list(self.velocity_index)]
        nr, nv = math.sqrt(r @ r), math.sqrt(v @ v)
        # The norms are not differentiable at 0 (nor the offset limit at ‖r‖ = offset); the
        # zero subgradient is used there.
        if nr > self.offset and nr > 0.0:
            g[list(self.position_index)] = self.slope * r / nr
        if nv > 0.0:
            g[list(self.velocity_index)] = -v / nv
        return g


@dataclass(frozen=True)
class VelocityCap:
    """Per-axis speed cap φ = v_max² − v_i² (m²/s²).

    Attributes:
        index: index of the velocity component in the state.
        v_max: maximum speed along that axis (m/s).
        name: constraint name.
    """

    index: int
    v_max: float
    name: str

    def __call__(self, state: FloatArray) -> float:
        return float(self.v_max**2 - state[self.index] ** 2)

    def gradient(self, state: FloatArray) -> FloatArray:
        g = np.zeros_like(state, dtype=np.float64)
        g[self.index] = -2.0 * state[self.index]
        return g


@dataclass(frozen=True)
class AbsLimit:
    """Bound on one state component φ = limit − |s_i|.

    Attributes:
        index: index of the bounded component.
        limit: the bound (units of that component).
        name: constraint name.
    """

    index: int
    limit: float
    name: str

    def __call__(self, state: FloatArray) -> float:
        return float(self.limit - abs(state[self.index]))

    def gradient(self, state: FloatArray) -> FloatArray:
        g = np.zeros_like(state, dtype=np.float64)
        g[self.index] = -float(np.sign(state[self.index]))
        return g
