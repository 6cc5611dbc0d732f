"""The velocity-cap screen: a proof from two norms of the state that no cap row can bind."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from rta_ablation.envs.interface import FloatArray, VelocityCap
from rta_ablation.rta.barriers import BarrierSet, Polynomial, SmoothSpeedLimit


class CapScreen:
    """A proof, from two norms of the state, that no velocity-cap row can bind.

    The cap row of cap i at prediction point k is
    −2·v_{k,i}·(S_k(A_c s + B_c u))_i + α_i(v_max² − v_{k,i}²) ≥ 0 with v_{k,i} = (P_k s)_i
    (P_k = S_k = I for the explicit design; the unsaturated backup's M^k for the implicit
    one). For states with |r_j| ≤ ρ and |v_j| ≤ ν and for every action in the box, sums of
    absolute entries bound |v_{k,i}| ≤ V = a·ρ + b·ν and |(S_k(A_c s + B_c u))_i| ≤
    D = c·ρ + d·ν + e, so while V < v_max the row's slack is at least
    α_i(v_max² − V²) − 2·V·D, a bound that only falls as ρ or ν grow. The screen fixes
    ρ* = `position_bound` and finds by bisection the largest ν* at which that bound is
    positive for every cap and point.

    A state with max|r_j| ≤ ρ* and max|v_j| ≤ ν* therefore has cap rows that every action
    in the box satisfies: leaving them out of the QP leaves its feasible set, and so its
    solution, unchanged, and they can never be the violated rows. (On docking ν* ≈ 9.3 m/s
    against speed limits below 1 m/s: the caps only matter far outside the task.)

    Attributes:
        position_bound: ρ* (state units of the position block).
        velocity_bound: ν*; negative when no velocity can be certified (screen off).
    """

    def __init__(
        self,
        caps: list[VelocityCap],
        alphas: list[Polynomial],
        points: FloatArray,
        sens: FloatArray,
        a_c: FloatArray,
        b_c: FloatArray,
        u_bound: FloatArray,
        position_index: tuple[int, ...],
        velocity_index: tuple[int, ...],
        position_bound: float = 1e4,
    ) -> None:
        pos, vel = list(position_index), list(velocity_index)
        self._pos = slice(pos[0], pos[-1] + 1)
        self._vel = slice(vel[0], vel[-1] + 1)
        self.position_bound = float(position_bound)
        n = a_c.shape[0]
        covered = sorted(pos + vel) == list(range(n))
        drift = np.abs(np.einsum("kij,jl->kil", sens, a_c))  # |S_k A_c|
        push = np.abs(np.einsum("kij,jm->kim", sens, b_c)) @ np.abs(u_bound)  # (K, n)
        mag = np.abs(points)
        terms = []
        for cap, alpha in zip(caps, alphas, strict=True):
            i = cap.index
            for k in range(points.shape[0]):
                terms.append(
                    (
                        float(mag[k, i, pos].sum()),
                        float(mag[k, i, vel].sum()),
                        float(drift[k, i, pos].sum()),
                        float(drift[k, i, vel].sum()),
                        float(push[k, i]),
                        cap.v_max,
                        alpha,
                    )
                )
        self._terms = terms
        self.velocity_bound = -1.0
        if covered and terms and self.lower_bound(self.position_bound, 0.0) > 0.0:
            lo, hi = 0.0, max(t[5] for t in terms)
            for _ in range(80):
                mid = 0.5 * (lo + hi)
                if self.lower_bound(self.position_bound, mid) > 0.0:
                    lo = mid
                else:
                    hi = mid
            self.velocity_bound = lo

    @classmethod
    def for_barriers(
        cls,
        barriers: BarrierSet,
        points: FloatArray,
        sens: FloatArray,
        a_c: FloatArray,
        b_c: FloatArray,
        u_bound: FloatArray,
    ) -> CapScreen | None:
        """The screen for a speed limit followed by velocity caps (the docking layout); None
        for another layout or when no velocity can be certified.

        Args:
            barriers: the filter's barriers.
            points: P_k, the map from the state to each prediction point (K × n × n).
            sens: S_k, the sensitivity of each point to the state (K × n × n).
            a_c: the continuous model's state matrix.
            b_c: the continuous model's input matrix.
            u_bound: the largest |u_j| in the action box.
        """
        first, rest = barriers.barriers[0], barriers.barriers[1:]
        if not rest or not isinstance(first.h, SmoothSpeedLimit):
            return None
        caps = [b.h for b in rest if isinstance(b.h, VelocityCap)]
        if len(caps) != len(rest):
            return None
        screen = cls(
            caps,
            [b.alpha for b in rest],
            points,
            sens,
            a_c,
            b_c,
            u_bound,
            first.h.position_index,
            first.h.velocity_index,
        )
        return screen if screen.velocity_bound > 0.0 else None

    def lower_bound(self, rho: float, nu: float) -> float:
        """The smallest slack any cap row can have over the state box (ρ, ν) and every
        action (−inf when a predicted speed could reach a cap)."""
        low = math.inf
        for a, b, c, d, e, v_max, alpha in self._terms:
            v = a * rho + b * nu
            if v >= v_max:
                return -math.inf
            h = v_max * v_max - v * v
            low = min(
                low, alpha.linear * h + alpha.cubic * h * h * h - 2.0 * v * (c * rho + d * nu + e)
            )
        return low

    def clear_rows(self, states: FloatArray) -> NDArray[np.bool_]:
        """`clear` of each row of `states` (k × n)."""
        vel = np.abs(states[:, self._vel]).max(axis=1) <= self.velocity_bound
        return vel & (np.abs(states[:, self._pos]).max(axis=1) <= self.position_bound)

    def clear(self, x: list[float]) -> bool:
        """True when the state (as a list) is inside the certified box."""
        return (
            max(map(abs, x[self._vel])) <= self.velocity_bound
            and max(map(abs, x[self._pos])) <= self.position_bound
        )
