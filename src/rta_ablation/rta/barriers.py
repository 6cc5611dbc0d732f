"""Barrier functions h(s) ≥ 0 with their class-κ strengtheners α, evaluated one state or many."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from rta_ablation.envs.interface import Constraint, FloatArray, VelocityCap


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
    everywhere (the `act3` profile). Positions and velocities must each be a contiguous
    block of the state.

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
    _r: slice = field(init=False, repr=False, compare=False)
    _v: slice = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for idx in (self.position_index, self.velocity_index):
            if list(idx) != list(range(idx[0], idx[0] + len(idx))):
                raise ValueError(f"SmoothSpeedLimit needs contiguous indices, got {idx}")
        object.__setattr__(self, "_r", slice(self.position_index[0], self.position_index[-1] + 1))
        object.__setattr__(self, "_v", slice(self.velocity_index[0], self.velocity_index[-1] + 1))

    def __call__(self, state: FloatArray) -> float:
        r, v = state[self._r], state[self._v]
        nr = math.sqrt(float(r @ r) + self.delta)
        nv = math.sqrt(float(v @ v) + self.delta)
        return self.v0 + self.slope * nr - nv - self.offset

    def batch(self, states: FloatArray) -> FloatArray:
        """Values at each row of `states` (k × n)."""
        r, v = states[:, self._r], states[:, self._v]
        nr = np.sqrt(np.einsum("ij,ij->i", r, r) + self.delta)
        nv = np.sqrt(np.einsum("ij,ij->i", v, v) + self.delta)
        return np.asarray(self.v0 - self.offset + self.slope * nr - nv)

    def gradient(self, state: FloatArray) -> FloatArray:
        return np.asarray(self.batch_gradient(state[None, :])[0])

    def value_gradient(self, state: FloatArray) -> tuple[float, FloatArray]:
        """Value and gradient at one state (plain float arithmetic for the norms)."""
        r, v = state[self._r], state[self._v]
        nr = math.sqrt(float(r @ r) + self.delta)
        nv = math.sqrt(float(v @ v) + self.delta)
        g = np.zeros(state.shape[0])
        if nr > 0.0:
            g[self._r] = (self.slope / nr) * r
        if nv > 0.0:
            g[self._v] = v / -nv
        return self.v0 + self.slope * nr - nv - self.offset, g

    def batch_value_gradient(self, states: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Values (k,) and gradients (k × n) at each row of `states`, sharing the norms."""
        r, v = states[:, self._r], states[:, self._v]
        nr = np.sqrt(np.einsum("ij,ij->i", r, r) + self.delta)
        nv = np.sqrt(np.einsum("ij,ij->i", v, v) + self.delta)
        g = np.zeros_like(states)
        g[:, self._r] = (self.slope / np.maximum(nr, 1e-300))[:, None] * r
        g[:, self._v] = v / -np.maximum(nv, 1e-300)[:, None]
        return self.v0 + self.slope * nr - nv - self.offset, g

    def batch_gradient(self, states: FloatArray) -> FloatArray:
        """Gradients at each row of `states` (k × n); the zero subgradient at a kink."""
        r, v = states[:, self._r], states[:, self._v]
        # Where a norm is 0 its vector is 0 too, so dividing by a tiny floor gives the zero
        # subgradient there without a branch.
        nr = np.maximum(np.sqrt((r * r).sum(axis=1, keepdims=True) + self.delta), 1e-300)
        nv = np.maximum(np.sqrt((v * v).sum(axis=1, keepdims=True) + self.delta), 1e-300)
        g = np.zeros_like(states)
        g[:, self._r] = (self.slope / nr) * r
        g[:, self._v] = v / -nv
        return g


@dataclass(frozen=True)
class HalfSpace:
    """Affine barrier h(s) = offset + weights·s (a half-space of the state space).

    Attributes:
        weights: one coefficient per state component (units of h per state unit).
        offset: the constant term (units of h).
        name: barrier name.
    """

    weights: tuple[float, ...]
    offset: float
    name: str
    _w: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_w", np.asarray(self.weights, dtype=np.float64))

    def __call__(self, state: FloatArray) -> float:
        return float(self.offset + self._w @ state)

    def batch(self, states: FloatArray) -> FloatArray:
        """Values at each row of `states` (k × n)."""
        return np.asarray(self.offset + states @ self._w)

    def gradient(self, state: FloatArray) -> FloatArray:
        return self._w.copy()

    def batch_gradient(self, states: FloatArray) -> FloatArray:
        """Gradients at each row of `states` (k × n): the weights on every row."""
        return np.asarray(np.broadcast_to(self._w, states.shape).copy())

    def value_gradient(self, state: FloatArray) -> tuple[float, FloatArray]:
        """Value and gradient at one state."""
        return self(state), self._w.copy()

    def batch_value_gradient(self, states: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Values (k,) and gradients (k × n) at each row of `states`."""
        return self.batch(states), self.batch_gradient(states)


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
    """A fixed list of barriers, evaluated together on one state or a batch of states.

    Velocity caps are evaluated together in one array operation; every other barrier
    through its own `batch` (or per-state calls when it has none).
    """

    def __init__(self, barriers: Sequence[Barrier]) -> None:
        if not barriers:
            raise ValueError("a filter needs at least one barrier constraint")
        caps = [b for b in barriers if isinstance(b.h, VelocityCap)]
        others = [b for b in barriers if not isinstance(b.h, VelocityCap)]
        # Caps last, in the order given; `names` follows the evaluation order.
        self.barriers = tuple(others + caps)
        self.names = tuple(b.name for b in self.barriers)
        self._others = tuple(others)
        self._batch = tuple(getattr(b.h, "batch", None) for b in others)
        self._batch_gradient = tuple(getattr(b.h, "batch_gradient", None) for b in others)
        cap_functions = [b.h for b in caps if isinstance(b.h, VelocityCap)]
        self._cap_index = np.array([h.index for h in cap_functions], dtype=np.intp)
        self._cap_vmax2 = np.array([h.v_max**2 for h in cap_functions])
        self._cap_lin = np.array([b.alpha.linear for b in caps])
        self._cap_cub = np.array([b.alpha.cubic for b in caps])
        self._n_caps = len(caps)
        self._rows = np.arange(len(caps))
        self._lin = np.array([b.alpha.linear for b in self.barriers])[:, None]
        self._cub = np.array([b.alpha.cubic for b in self.barriers])[:, None]
        self._value_gradient = tuple(getattr(b.h, "batch_value_gradient", None) for b in others)
        self._value_gradient_at = tuple(getattr(b.h, "value_gradient", None) for b in others)
        self._fast_min = self._speed_and_caps_min() if caps or others else None
        self.violated_flat = self._speed_and_caps_violated()
        """For the docking layout, `violated_flat(x, n)` gives the names of the barriers
        negative at any of the states laid end to end in the float list `x` (n values
        each), as `violated` does; None for other sets."""

    def min_rate(self, states: FloatArray, directions: FloatArray) -> float:
        """min over barriers c and rows k of ∇h_c(x_k)·d_k + α_c(h_c(x_k)).

        This is the smallest slack of the barrier rows ∇h(x_k)·d_k + α(h(x_k)) ≥ 0 for
        given directions d_k (e.g. S_k·(A_c s + B_c u) for a fixed u): the ASIF filters use
        it to decide, before building the rows, whether the desired action meets them all.
        """
        h, grads = self.evaluate(states)
        return float(((grads * directions[None, :, :]).sum(axis=2) + self.alphas(h)).min())

    def _speed_and_caps_violated(self) -> Callable[[list[float], int], tuple[str, ...]] | None:
        if len(self._others) != 1 or not isinstance(self._others[0].h, SmoothSpeedLimit):
            return None
        speed = self._others[0].h
        r0, r1, v0, v1 = speed._r.start, speed._r.stop, speed._v.start, speed._v.stop
        delta, base, slope = speed.delta, speed.v0 - speed.offset, speed.slope
        caps = [(int(i), float(v2)) for i, v2 in zip(self._cap_index, self._cap_vmax2, strict=True)]
        names = self.names
        self._flat = (speed._r, speed._v, delta, base, slope, caps)

        def violated(x: list[float], n: int) -> tuple[str, ...]:
            bad = [False] * len(names)
            for start in range(0, len(x), n):
                r = x[start + r0 : start + r1]
                v = x[start + v0 : start + v1]
                nr = math.sqrt(sum(c * c for c in r) + delta)
                nv = math.sqrt(sum(c * c for c in v) + delta)
                if base + slope * nr - nv < 0.0:
                    bad[0] = True
                for j, (i, vmax2) in enumerate(caps, start=1):
                    if vmax2 - x[start + i] * x[start + i] < 0.0:
                        bad[j] = True
            return tuple(name for name, b in zip(names, bad, strict=True) if b)

        return violated

    def violated_rows(self, states: FloatArray) -> NDArray[np.bool_] | None:
        """For the docking layout, whether some barrier is negative at some state of each
        row of `states` (k × T × n): `violated_flat` of each row's T states laid end to end,
        bitwise (the same float operations, elementwise); None for other sets."""
        if self.violated_flat is None:
            return None
        r, v, delta, base, slope, caps = self._flat

        def norm(part: FloatArray) -> FloatArray:
            # `sum(c * c for c in part)`: from 0, left to right.
            total = 0 + part[..., 0] * part[..., 0]
            for j in range(1, part.shape[-1]):
                total = total + part[..., j] * part[..., j]
            return np.sqrt(total + delta)

        bad = base + slope * norm(states[..., r]) - norm(states[..., v]) < 0.0
        for index, vmax2 in caps:
            bad |= vmax2 - states[..., index] * states[..., index] < 0.0
        return np.asarray(bad.any(axis=-1))

    def _speed_and_caps_min(self) -> Callable[[FloatArray], float] | None:
        """For the docking layout (one speed limit plus velocity caps sharing one v_max): the
        smallest barrier value over many states from one squared copy of them. None for
        other sets, which use `values`."""
        if len(self._others) != 1 or not isinstance(self._others[0].h, SmoothSpeedLimit):
            return None
        if self._n_caps and len(set(self._cap_vmax2.tolist())) != 1:
            return None
        speed = self._others[0].h
        n = speed.velocity_index[-1] + 1
        selector = np.zeros((max(n, int(self._cap_index.max(initial=0)) + 1), 2))
        selector[list(speed.position_index), 0] = 1.0
        selector[list(speed.velocity_index), 1] = 1.0
        delta, base, slope = speed.delta, speed.v0 - speed.offset, speed.slope
        caps, vmax2 = self._cap_index, float(self._cap_vmax2[0]) if self._n_caps else 0.0

        def smallest(states: FloatArray) -> float:
            sq = states * states
            norms = np.sqrt(sq @ selector[: states.shape[1]] + delta)
            low = float((base + slope * norms[:, 0] - norms[:, 1]).min())
            if caps.size:
                low = min(low, vmax2 - float(sq[:, caps].max()))
            return low

        return smallest

    def __len__(self) -> int:
        return len(self.barriers)

    def values_at(self, state: FloatArray) -> FloatArray:
        """h_c at one state: array (len(barriers),)."""
        out = np.empty(len(self.barriers))
        for i, b in enumerate(self._others):
            out[i] = b.h(state)
        if self._n_caps:
            v = state[self._cap_index]
            out[len(self._others) :] = self._cap_vmax2 - v * v
        return out

    def values(self, states: FloatArray) -> FloatArray:
        """h_c at each row: array (len(barriers), k)."""
        out = np.empty((len(self.barriers), states.shape[0]))
        for i, (b, batch) in enumerate(zip(self._others, self._batch, strict=True)):
            out[i] = batch(states) if batch else [b.h(s) for s in states]
        if self._n_caps:
            v = states[:, self._cap_index].T
            out[len(self._others) :] = self._cap_vmax2[:, None] - v * v
        return out

    def gradients(self, states: FloatArray) -> FloatArray:
        """∇h_c at each row: array (len(barriers), k, n)."""
        out = np.zeros((len(self.barriers), states.shape[0], states.shape[1]))
        for i, (b, batch) in enumerate(zip(self._others, self._batch_gradient, strict=True)):
            out[i] = batch(states) if batch else [b.h.gradient(s) for s in states]
        if self._n_caps:
            rows = len(self._others) + self._rows
            out[rows, :, self._cap_index] = -2.0 * states[:, self._cap_index].T
        return out

    def alphas(self, h: FloatArray) -> FloatArray:
        """α_c applied to each row of `h` (len(barriers), k)."""
        return np.asarray(self._lin * h + self._cub * (h * h * h))

    def evaluate_at(self, state: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Values (len(barriers),) and gradients (len(barriers), n) at one state."""
        values = np.empty(len(self.barriers))
        grads = np.zeros((len(self.barriers), state.shape[0]))
        for i, (b, fused) in enumerate(zip(self._others, self._value_gradient_at, strict=True)):
            if fused is not None:
                values[i], grads[i] = fused(state)
            else:
                values[i], grads[i] = b.h(state), b.h.gradient(state)
        if self._n_caps:
            first = len(self._others)
            v = state[self._cap_index]
            values[first:] = self._cap_vmax2 - v * v
            grads[first + self._rows, self._cap_index] = -2.0 * v
        return values, grads

    def evaluate(self, states: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Values (len(barriers), k) and gradients (len(barriers), k, n) in one pass."""
        k, n = states.shape
        values = np.empty((len(self.barriers), k))
        grads = np.zeros((len(self.barriers), k, n))
        for i, (b, fused) in enumerate(zip(self._others, self._value_gradient, strict=True)):
            if fused is not None:
                values[i], grads[i] = fused(states)
            else:
                values[i] = [b.h(x) for x in states]
                grads[i] = [b.h.gradient(x) for x in states]
        if self._n_caps:
            first = len(self._others)
            v = states[:, self._cap_index].T
            values[first:] = self._cap_vmax2[:, None] - v * v
            grads[first + self._rows, :, self._cap_index] = -2.0 * v
        return values, grads

    def violated_at(self, state: FloatArray) -> tuple[str, ...]:
        """Names of the barriers negative at `state`."""
        values = self.values_at(state)
        if values.min() >= 0.0:
            return ()
        return tuple(n for n, h in zip(self.names, values, strict=True) if h < 0.0)

    def violated(self, states: FloatArray) -> tuple[str, ...]:
        """Names of the barriers negative at any row of `states`."""
        if self._fast_min is not None and self._fast_min(states) >= 0.0:
            return ()
        values = self.values(states)
        if values.min() >= 0.0:
            return ()
        return tuple(n for n, row in zip(self.names, values, strict=True) if row.min() < 0.0)
