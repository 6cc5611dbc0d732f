"""Backup controllers: the docking "stop" LQR and the pendulum's saturated angle feedback."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from rta_ablation.envs.batch import rows_matvec
from rta_ablation.envs.interface import FloatArray


class StopLQR:
    """u_b(s) = sat(−K_v·v): the LQR toward the current position at rest (velocity block only).

    K = R⁻¹BᵀP with P from the continuous algebraic Riccati equation of (A_c, B_c) with
    Q = q·I and R = r·I. Saturation is per axis to [low, high].
    """

    def __init__(
        self,
        a_c: FloatArray,
        b_c: FloatArray,
        velocity_index: tuple[int, ...],
        low: FloatArray,
        high: FloatArray,
        q: float = 0.05,
        r: float = 1000.0,
    ) -> None:
        n, m = b_c.shape
        p = scipy.linalg.solve_continuous_are(a_c, b_c, q * np.eye(n), r * np.eye(m))
        self.gain = np.linalg.solve(r * np.eye(m), b_c.T @ p)
        self.velocity_index = velocity_index
        self.k_v = np.ascontiguousarray(self.gain[:, list(velocity_index)])
        # The same feedback as a full-state gain (zero on positions), for closed-loop matrices.
        self.k_full = np.zeros_like(self.gain)
        self.k_full[:, list(velocity_index)] = self.k_v
        self.low = np.asarray(low, dtype=np.float64)
        self.high = np.asarray(high, dtype=np.float64)
        self._v0, self._v1 = velocity_index[0], velocity_index[-1] + 1

    def __call__(self, state: FloatArray) -> FloatArray:
        u = -(self.k_v @ state[self._v0 : self._v1])
        return np.minimum(np.maximum(u, self.low), self.high)

    def rows(self, states: FloatArray) -> FloatArray:
        """The action at each row of `states` (k × n), each bitwise `self(row)`: the
        one-vector products of `envs.batch.rows_matvec`."""
        u = -rows_matvec(self.k_v, states[:, self._v0 : self._v1])
        return np.minimum(np.maximum(u, self.low), self.high)

    def unsaturated(self, states: FloatArray) -> FloatArray:
        """−K_v·v for each row of `states` (k × m), before saturation."""
        return np.asarray(-(states[:, self._v0 : self._v1] @ self.k_v.T))


@dataclass(frozen=True)
class AngleFeedback:
    """u_b = clip(−gain·θ − damping·ω, low, high) for a state holding an angle θ (rad) at
    `index` and its rate ω (rad/s) at `rate_index`.

    Attributes:
        gain: feedback gain (N·m/rad); the pendulum designs use 32/π.
        low, high: torque bounds (N·m).
        index: position of θ in the state.
        damping: rate feedback (N·m·s/rad); 0 is the paper's undamped backup.
        rate_index: position of ω in the state.
    """

    gain: float
    low: float
    high: float
    index: int = 0
    damping: float = 0.0
    rate_index: int = 1

    def unsaturated(self, state: FloatArray) -> float:
        """−gain·θ − damping·ω before the bounds."""
        u = -self.gain * float(state[self.index])
        if self.damping:
            u -= self.damping * float(state[self.rate_index])
        return u

    def __call__(self, state: FloatArray) -> FloatArray:
        return np.array([min(max(self.unsaturated(state), self.low), self.high)])

    def jacobian(self, state: FloatArray) -> FloatArray:
        """∂u_b/∂s (1 × n): the feedback row inside the bounds, zero where saturated."""
        row = np.zeros((1, state.shape[0]))
        if self.low <= self.unsaturated(state) <= self.high:
            row[0, self.index] = -self.gain
            row[0, self.rate_index] -= self.damping
        return row
