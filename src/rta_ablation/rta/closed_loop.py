"""Backup closed loops: the trajectories (and sensitivities) both filter families predict."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from rta_ablation.envs.interface import Dynamics, FloatArray
from rta_ablation.rta.barriers import BarrierSet

Controller = Callable[[FloatArray], FloatArray]
"""A backup controller: the action (within the action bounds) at a state."""


class LinearisableDynamics(Dynamics, Protocol):
    """A plant model that also gives its Jacobians (the discrete-time implicit ASIF's)."""

    def jacobians(self, state: FloatArray, action: FloatArray) -> tuple[FloatArray, FloatArray]:
        """∂step/∂s (n × n) and ∂step/∂u (n × m) at (`state`, `action`)."""
        ...


class LinearisableController(Protocol):
    """A backup controller that also gives ∂u_b/∂s (m × n)."""

    def __call__(self, state: FloatArray) -> FloatArray: ...

    def jacobian(self, state: FloatArray) -> FloatArray:
        """∂u_b/∂s at `state` (m × n)."""
        ...


@dataclass(frozen=True)
class BoxSet:
    """States with |s_i| ≤ bound_i for every i: a set the backup is known to recover from.

    Attributes:
        bounds: per-component bound (state units).
    """

    bounds: tuple[float, ...]

    def __call__(self, state: FloatArray) -> bool:
        return bool(np.all(np.abs(state) <= np.asarray(self.bounds)))


class LinearClosedLoop:
    """Backup trajectories of s' = A s + B sat(−K s) computed in one product when unsaturated.

    The powers M^k of M = A − B K are precomputed; a trajectory along which −K s stays inside
    the bounds is exactly `powers @ s`. Otherwise it is stepped one state at a time.
    """

    def __init__(
        self,
        model: Dynamics,
        a: FloatArray,
        b: FloatArray,
        backup: Controller,
        k_full: FloatArray,
        steps: int,
    ) -> None:
        self.model, self.backup, self.steps = model, backup, steps
        self.k_full = k_full
        m = a - b @ k_full
        powers = [np.eye(a.shape[0])]
        for _ in range(steps):
            powers.append(m @ powers[-1])
        self.powers = np.stack(powers)  # (steps + 1, n, n): M^0 .. M^steps
        self.stacked = self.powers.reshape(-1, a.shape[0])
        self.low, self.high = model.action_low, model.action_high
        # Backup actions along the unsaturated trajectory, −K M^k s for k < steps, in one
        # product; saturation is then one comparison with the bounds' centre and half-width.
        self._u_stacked = np.concatenate([-k_full @ p for p in powers[:-1]]) if steps else None
        self._centre = np.tile((self.high + self.low) / 2.0, steps)
        self._half = np.tile((self.high - self.low) / 2.0, steps)

    def unsaturated(self, start: FloatArray) -> bool:
        """The backup stays inside its bounds along the whole window from `start`, so the
        trajectory is exactly `powers @ start`."""
        return self._u_stacked is None or bool(
            (np.abs(self._u_stacked @ start - self._centre) <= self._half).all()
        )

    def unsaturated_check(
        self, barriers: BarrierSet
    ) -> Callable[[FloatArray], tuple[str, ...] | None] | None:
        """A `fast_check` for an implicit simplex: the barriers violated along the
        trajectory, on plain floats while the backup is unsaturated (None otherwise); None
        when the barriers have no float evaluation."""
        violated_flat = barriers.violated_flat
        if violated_flat is None:
            return None
        n = self.powers.shape[1]

        def check(start: FloatArray) -> tuple[str, ...] | None:
            if not self.unsaturated(start):
                return None
            return violated_flat((self.stacked @ start).tolist(), n)

        return check

    def trajectory(self, start: FloatArray) -> FloatArray:
        """States φ_0 = start, …, φ_steps under the saturated backup: array (steps + 1, n)."""
        if self.unsaturated(start):
            return (self.stacked @ start).reshape(self.steps + 1, start.shape[0])
        traj = np.empty((self.steps + 1, start.shape[0]))
        traj[0] = start
        for k in range(self.steps):
            traj[k + 1] = self.model.step(traj[k], self.backup(traj[k]))
        return traj


class NonlinearClosedLoop:
    """Backup trajectories φ_{k+1} = step(φ_k, u_b(φ_k)) of a nonlinear plant, with their
    sensitivities S_k = ∂φ_k/∂φ_0.

    S_0 = I and S_{k+1} = (A_k + B_k K_k) S_k with A_k, B_k the plant's Jacobians and K_k
    the backup's at φ_k (the chain rule through one closed-loop step). `rollout(start)` may
    replace the generic loop of `sensitivities` with an equivalent specialised one (tests
    check the two agree to rounding).
    """

    def __init__(
        self,
        model: LinearisableDynamics,
        backup: LinearisableController,
        steps: int,
        rollout: Callable[[FloatArray], tuple[FloatArray, FloatArray]] | None = None,
    ) -> None:
        if steps < 0:
            raise ValueError(f"closed-loop steps must be >= 0, got {steps}")
        self.model, self.backup, self.steps = model, backup, steps
        self.rollout = rollout

    def trajectory(self, start: FloatArray) -> FloatArray:
        """States φ_0 = start, …, φ_steps: array (steps + 1, n)."""
        if self.rollout is not None:
            return self.rollout(start)[0]
        traj = np.empty((self.steps + 1, start.shape[0]))
        traj[0] = start
        for k in range(self.steps):
            traj[k + 1] = self.model.step(traj[k], self.backup(traj[k]))
        return traj

    def sensitivities(self, start: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The trajectory (steps + 1, n) and S_k (steps + 1, n, n)."""
        if self.rollout is not None:
            return self.rollout(start)
        return self.reference_sensitivities(start)

    def reference_sensitivities(self, start: FloatArray) -> tuple[FloatArray, FloatArray]:
        """`sensitivities` by the plain definition (a `rollout` must agree with it)."""
        n = start.shape[0]
        traj = np.empty((self.steps + 1, n))
        sens = np.empty((self.steps + 1, n, n))
        traj[0], sens[0] = start, np.eye(n)
        for k in range(self.steps):
            u = self.backup(traj[k])
            a, b = self.model.jacobians(traj[k], u)
            traj[k + 1] = self.model.step(traj[k], u)
            sens[k + 1] = (a + b @ self.backup.jacobian(traj[k])) @ sens[k]
        return traj, sens
