"""Backup controllers: the docking "stop" LQR and the pendulum's saturated angle feedback."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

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

    def unsaturated(self, states: FloatArray) -> FloatArray:
        """−K_v·v for each row of `states` (k × m), before saturation."""
        return np.asarray(-(states[:, self._v0 : self._v1] @ self.k_v.T))


@dataclass(frozen=True)
class AngleFeedback:
    """u_b = clip(−gain·θ, low, high) for a state whose component `index` is an angle (rad).

    Attributes:
        gain: feedback gain (N·m/rad); the pendulum design uses 32/π.
        low, high: torque bounds (N·m).
        index: position of θ in the state.
    """

    gain: float
    low: float
    high: float
    index: int = 0

    def __call__(self, state: FloatArray) -> FloatArray:
        return np.array([min(max(-self.gain * float(state[self.index]), self.low), self.high)])
