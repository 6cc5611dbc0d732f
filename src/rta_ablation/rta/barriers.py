"""Barrier functions h(s) ≥ 0 with their class-κ strengtheners α, evaluated one state or many."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rta_ablation.envs.interface import Constraint, FloatArray


@dataclass(frozen=True)
class Polynomial:
    """Strengthening function α(h) = linear·h + cubic·h³ (odd, increasing: class κ).

    Attributes:
        linear: coefficient of h.
        cubic: coefficient of h³.
    """

    linear: float
    cubic: float

    def __call__(self, h: FloatArray | float) -> FloatArray | float:
        return self.linear * h + self.cubic * h**3


@dataclass(frozen=True)
class SmoothSpeedLimit:
    """Speed limit h = v0 + slope·‖r‖_δ − ‖v‖_δ − offset with ‖z‖_δ = √(‖z‖² + delta).

    With delta = offset = 0 it is the env's `SpeedLimit`; delta > 0 makes it differentiable
    everywhere (the `act3` profile).

    Attributes:
        position_index, velocity_index: state layout.
        v0: allowed speed at the origin (m/s).
        slope: allowed speed gained per metre (1/s).
        delta: smoothing of both norms (m² and m²/s²).
        offset: constant tightening (m/s).
        name: barrier name.
    """

    position_index: tuple[int, ...]
    velocity_index: tuple[int, ...]
    v0: float
    slope: float
    delta: float = 0.0
    offset: float = 0.0
    name: str = "speed_limit"

    def __call__(self, state: FloatArray) -> float:
        return float(self.batch(state[None, :])[0])

    def batch(self, states: FloatArray) -> FloatArray:
        """Values at each row of `states` (k × n)."""
        r = states[:, self.position_index]
        v = states[:, self.velocity_index]
        nr = np.sqrt(np.einsum("ij,ij->i", r, r) + self.delta)
        nv = np.sqrt(np.einsum("ij,ij->i", v, v) + self.delta)
        return np.asarray(self.v0 + self.slope * nr - nv - self.offset)

    def gradient(self, state: FloatArray) -> FloatArray:
        return np.asarray(self.batch_gradient(state[None, :])[0])

    def batch_gradient(self, states: FloatArray) -> FloatArray:
        """Gradients at each row of `states` (k × n); the zero subgradient at a kink."""
        r = states[:, self.position_index]
        v = states[:, self.velocity_index]
        nr = np.sqrt(np.einsum("ij,ij->i", r, r) + self.delta)[:, None]
        nv = np.sqrt(np.einsum("ij,ij->i", v, v) + self.delta)[:, None]
        g = np.zeros_like(states)
        with np.errstate(invalid="ignore", divide="ignore"):
            g[:, self.position_index] = np.where(nr > 0.0, self.slope * r / nr, 0.0)
            g[:, self.velocity_index] = np.where(nv > 0.0, -v / nv, 0.0)
        return g


@dataclass(frozen=True)
class AxisSpeedCap:
    """Velocity cap h = v_max² − v_i² along one axis (m²/s²).

    Attributes:
        index: velocity component index.
        v_max: cap (m/s).
        name: barrier name.
    """

    index: int
    v_max: float
    name: str

    def __call__(self, state: FloatArray) -> float:
        return float(self.v_max**2 - state[self.index] ** 2)

    def batch(self, states: FloatArray) -> FloatArray:
        """Values at each row of `states`."""
        return np.asarray(self.v_max**2 - states[:, self.index] ** 2)

    def gradient(self, state: FloatArray) -> FloatArray:
        return np.asarray(self.batch_gradient(state[None, :])[0])

    def batch_gradient(self, states: FloatArray) -> FloatArray:
        """Gradients at each row of `states`."""
        g = np.zeros_like(states)
        g[:, self.index] = -2.0 * states[:, self.index]
        return g


@dataclass(frozen=True)
class Barrier:
    """One barrier constraint of a filter: h (a Constraint) with its strengthener α.

    Attributes:
        h: the function; batch evaluation is used when it offers `batch`/`batch_gradient`.
        alpha: class-κ strengthener used by ASIF filters.
    """

    h: Constraint
    alpha: Polynomial

    @property
    def name(self) -> str:
        """The barrier's name (that of its function)."""
        return self.h.name


class BarrierSet:
    """A fixed list of barriers, evaluated together on one state or a batch of states."""

    def __init__(self, barriers: Sequence[Barrier]) -> None:
        if not barriers:
            raise ValueError("a filter needs at least one barrier constraint")
        self.barriers = tuple(barriers)
        self.names = tuple(b.name for b in self.barriers)

    def __len__(self) -> int:
        return len(self.barriers)

    def values(self, states: FloatArray) -> FloatArray:
        """h_c at each row: array (len(barriers), k)."""
        rows = []
        for b in self.barriers:
            batch = getattr(b.h, "batch", None)
            rows.append(batch(states) if batch else np.array([b.h(s) for s in states]))
        return np.vstack(rows)

    def gradients(self, states: FloatArray) -> FloatArray:
        """∇h_c at each row: array (len(barriers), k, n)."""
        out = []
        for b in self.barriers:
            batch = getattr(b.h, "batch_gradient", None)
            out.append(batch(states) if batch else np.array([b.h.gradient(s) for s in states]))
        return np.stack(out)

    def alphas(self, h: FloatArray) -> FloatArray:
        """α_c applied to each row of `h` (len(barriers), k)."""
        return np.vstack([b.alpha(h[i]) for i, b in enumerate(self.barriers)])

    def violated(self, states: FloatArray) -> tuple[str, ...]:
        """Names of the barriers negative at any row of `states`."""
        values = self.values(states)
        return tuple(n for n, row in zip(self.names, values, strict=True) if np.any(row < 0.0))

