"""The filter contract: the result of one filtering step and the protocol every filter follows."""

from __future__ import annotations

import math
from typing import Literal, NamedTuple, Protocol, runtime_checkable

import numpy as np

from rta_ablation.envs.interface import FloatArray, InvalidActionError
from rta_ablation.errors import UserError

OnInfeasible = Literal["backup", "passthrough"]
ON_INFEASIBLE: tuple[str, ...] = ("backup", "passthrough")


class RTAConfigError(UserError, ValueError):
    """A filter was asked for with an unknown name, profile or parameter."""


class RTAResult(NamedTuple):
    """Outcome of filtering one desired action.

    Attributes:
        u_actual: the action to execute (within the action bounds).
        intervened: whether the filter changed the action (simplex: the backup was used;
            ASIF: ‖u_actual − u_desired‖₂ > the intervention tolerance).
        backup_used: the backup controller produced `u_actual`.
        active_constraints: names of the constraints that caused the intervention.
        infeasible: the QP had no solution (or the solver failed) and the fallback ran.
        solver_status: the QP solver's status text, "skipped" when the desired action already
            satisfied every barrier row, "projected" when an exact closed form solved the QP
            (the exact-infeasible case reports "primal infeasible"), "" for filters without
            a QP.

    A NamedTuple rather than a dataclass: one is made on every env step.
    """

    u_actual: FloatArray
    intervened: bool
    backup_used: bool = False
    active_constraints: tuple[str, ...] = ()
    infeasible: bool = False
    solver_status: str = ""


@runtime_checkable
class RTAFilter(Protocol):
    """A run time assurance filter: pure with respect to the env (it never steps it).

    A filter may also set `memoryless = True` (a class attribute, optional; see
    `memoryless`): a promise that `filter` and `backup` give bitwise the same result for the
    same arguments whatever was called before, so one instance can serve several episodes at
    once. Batched evaluation then plays the filter's episodes side by side; without the
    promise they are played one after another on one instance, as the sequential evaluation
    does.
    """

    name: str

    def filter(self, state: FloatArray, u_desired: FloatArray) -> RTAResult:
        """Return the action to execute in `state` given the agent's `u_desired`."""
        ...

    def reset(self) -> None:
        """Clear any memory kept between steps (called on every env reset)."""
        ...

    def backup(self, state: FloatArray) -> FloatArray:
        """The backup controller's action at `state` (within the action bounds)."""
        ...


@runtime_checkable
class OneStepPredictor(Protocol):
    """A filter that can say where the agent's desired action would take the plant
    (optional; the `nsa` training configuration needs it).

    The built-in filters predict with their own plant model: the simplex filters return the
    state their safety check simulates for `u_desired` (φ₁ of the desired action), the ASIF
    filters their model's one step under the clipped `u_desired`.
    """

    def predict(self, state: FloatArray, u_desired: FloatArray) -> FloatArray:
        """The next state the filter's model predicts from `state` under `u_desired`."""
        ...


def predicts(rta: object) -> bool:
    """Whether the filter offers `OneStepPredictor.predict`."""
    return callable(getattr(rta, "predict", None))


def check_inputs(
    state: object, u_desired: object, state_dim: int, action_dim: int
) -> tuple[FloatArray, FloatArray]:
    """Validate and convert a filter's inputs; raise InvalidActionError naming the bad one."""
    s = np.asarray(state, dtype=np.float64)
    u = np.asarray(u_desired, dtype=np.float64)
    if s.shape != (state_dim,):
        raise InvalidActionError(f"RTA state must have shape ({state_dim},), got {s.shape}")
    if u.shape != (action_dim,):
        raise InvalidActionError(f"RTA u_desired must have shape ({action_dim},), got {u.shape}")
    # Two dot products are the cheapest finiteness screen (NaN and inf propagate; an
    # overflow to inf only triggers the exact check below): this runs on every env step.
    if not math.isfinite(float(s @ s) + float(u @ u)):
        if not np.isfinite(s).all():
            raise InvalidActionError(f"RTA state contains NaN or inf: {s.tolist()}")
        if not np.isfinite(u).all():
            raise InvalidActionError(f"RTA u_desired contains NaN or inf: {u.tolist()}")
    return s, u


def memoryless(rta: RTAFilter) -> bool:
    """Whether the filter promises results that depend on their arguments only (its
    `memoryless` attribute; False when it does not say)."""
    return bool(getattr(rta, "memoryless", False))
