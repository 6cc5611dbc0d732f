"""The implicit ASIF's rows for a speed limit plus velocity caps, from forms precomputed once."""

from __future__ import annotations

import math

import numpy as np

from rta_ablation.envs.interface import FloatArray, VelocityCap
from rta_ablation.rta.barriers import BarrierSet, Polynomial, SmoothSpeedLimit
from rta_ablation.rta.closed_loop import LinearClosedLoop


class TrajectoryRowKernel:
    """The implicit ASIF's rows for a speed limit plus velocity caps, without the trajectory.

    While the backup stays unsaturated, φ_k = M^k s and every quantity a row needs is a
    linear or quadratic form in s: ‖r_k‖², ‖v_k‖², r_k·(S_k A_c s)_r, v_k·(S_k A_c s)_v are
    sᵀ W s for precomputed W; r_kᵀ(S_k B_c)_r and v_kᵀ(S_k B_c)_v are sᵀ E; the caps need
    (φ_k)_i and (S_k A_c s)_i. Three matrix-vector products give them all; the rest is a few
    operations per point on plain floats. `rows` returns None when the backup would saturate
    (the caller then uses the general construction).
    """

    def __init__(
        self,
        closed_loop: LinearClosedLoop,
        sk_b: FloatArray,
        a_c: FloatArray,
        speed: SmoothSpeedLimit,
        alpha_speed: Polynomial,
        caps: list[VelocityCap],
        alpha_caps: list[Polynomial],
    ) -> None:
        powers = closed_loop.powers  # (K, n, n); S_k = M^k too
        pos, vel = list(speed.position_index), list(speed.velocity_index)
        drift = np.einsum("kij,jl->kil", powers, a_c)  # S_k A_c
        quad = []
        for pk, dk in zip(powers, drift, strict=True):
            pr, pv = pk[pos], pk[vel]
            quad += [pr.T @ pr, pv.T @ pv, pr.T @ dk[pos], pv.T @ dk[vel]]
        self._quad = np.stack(quad).reshape(-1, powers.shape[2])  # (4K·n, n)
        self._k = powers.shape[0]
        self._n = powers.shape[2]
        self._lin = (
            np.concatenate(
                [
                    np.stack([pk[pos].T @ qk[pos] for pk, qk in zip(powers, sk_b, strict=True)]),
                    np.stack([pk[vel].T @ qk[vel] for pk, qk in zip(powers, sk_b, strict=True)]),
                ]
            )
            .transpose(1, 0, 2)
            .reshape(powers.shape[2], -1)
        )  # (n, 2K·m)
        idx = [c.index for c in caps]
        self._caps_lin = np.concatenate(
            [powers[:, idx, :].transpose(1, 0, 2), drift[:, idx, :].transpose(1, 0, 2)]
        ).reshape(-1, powers.shape[2])  # (2·caps·K, n)
        self._cap_sens = sk_b[:, idx, :].transpose(1, 0, 2).tolist()  # caps × K × m
        self._caps = [
            (c.v_max**2, a.linear, a.cubic) for c, a in zip(caps, alpha_caps, strict=True)
        ]
        self._speed = (
            speed.v0 - speed.offset,
            speed.slope,
            speed.delta,
            alpha_speed.linear,
            alpha_speed.cubic,
        )
        self._m = sk_b.shape[2]
        self._closed_loop = closed_loop

    @classmethod
    def for_barriers(
        cls,
        closed_loop: LinearClosedLoop,
        sk_b: FloatArray,
        a_c: FloatArray,
        barriers: BarrierSet,
    ) -> TrajectoryRowKernel | None:
        """The kernel when the barriers are one speed limit followed by velocity caps; None
        otherwise."""
        first, rest = barriers.barriers[0], barriers.barriers[1:]
        if not isinstance(first.h, SmoothSpeedLimit) or not all(
            isinstance(b.h, VelocityCap) for b in rest
        ):
            return None
        caps = [b.h for b in rest if isinstance(b.h, VelocityCap)]
        return cls(closed_loop, sk_b, a_c, first.h, first.alpha, caps, [b.alpha for b in rest])

    def rows(self, state: FloatArray) -> tuple[FloatArray, FloatArray] | None:
        """(G, b) ordered barrier by barrier, then point; None if the backup saturates."""
        if not self._closed_loop.unsaturated(state):
            return None
        g_rows, b_vals = self.float_rows(state, caps=True)
        return np.array(g_rows), np.array(b_vals)

    def _speed_parts(
        self, state: FloatArray
    ) -> tuple[FloatArray, list[float], list[float], list[float]]:
        """Per point k of the speed-limit rows: the linear forms e (2K·m values), the
        weights w_r,k = slope/‖r_k‖_δ and w_v,k = −1/‖v_k‖_δ, and b_k."""
        q = ((self._quad @ state).reshape(-1, self._n) @ state).tolist()  # (4K,)
        base, slope, delta, a1, a3 = self._speed
        w_r, w_v, b_vals = [], [], []
        for k in range(self._k):
            rr, vv, rd, vd = q[4 * k], q[4 * k + 1], q[4 * k + 2], q[4 * k + 3]
            nr, nv = math.sqrt(max(rr, 0.0) + delta), math.sqrt(max(vv, 0.0) + delta)
            h = base + slope * nr - nv
            wr = slope / nr if nr > 0.0 else 0.0
            wv = -1.0 / nv if nv > 0.0 else 0.0
            w_r.append(wr)
            w_v.append(wv)
            b_vals.append(-(a1 * h + a3 * h * h * h) - (wr * rd + wv * vd))
        return state @ self._lin, w_r, w_v, b_vals

    def speed_slacks(
        self, state: FloatArray, u: FloatArray
    ) -> tuple[list[float], tuple[list[float], list[float], list[float], list[float]]]:
        """Slacks G u − b of the speed-limit rows at `u` (backup unsaturated, checked by the
        caller), without forming G: with g_k = w_r,k·e_r,k + w_v,k·e_v,k, g_k·u needs only
        e_r,k·u and e_v,k·u. The second value lets `speed_rows` build the rows."""
        lin_arr, w_r, w_v, b_vals = self._speed_parts(state)
        k_pts = self._k
        lu = (lin_arr.reshape(-1, self._m) @ u).tolist()  # e·u: K for r, then K for v
        slacks = [w_r[k] * lu[k] + w_v[k] * lu[k_pts + k] - b_vals[k] for k in range(k_pts)]
        return slacks, (lin_arr.tolist(), w_r, w_v, b_vals)

    def speed_rows(
        self, parts: tuple[list[float], list[float], list[float], list[float]]
    ) -> tuple[list[list[float]], list[float]]:
        """The speed-limit rows (G, b) as lists from `speed_slacks`' second value."""
        lin, w_r, w_v, b_vals = parts
        k_pts, m = self._k, self._m
        g_rows = []
        for k in range(k_pts):
            wr, wv = w_r[k], w_v[k]
            er = lin[k * m : (k + 1) * m]
            ev = lin[(k_pts + k) * m : (k_pts + k + 1) * m]
            g_rows.append([wr * x + wv * y for x, y in zip(er, ev, strict=True)])
        return g_rows, b_vals

    def float_rows(self, state: FloatArray, caps: bool) -> tuple[list[list[float]], list[float]]:
        """The rows as lists, for a state from which the backup is unsaturated (the caller
        checks); `caps=False` gives the speed-limit rows only."""
        lin_arr, w_r, w_v, b_speed = self._speed_parts(state)
        g_rows, b_vals = self.speed_rows((lin_arr.tolist(), w_r, w_v, list(b_speed)))
        if not caps:
            return g_rows, b_vals
        k_pts = self._k
        n_caps = len(self._caps)
        cap_terms = (self._caps_lin @ state).tolist()  # 2·caps·K
        for i, (vmax2, c1, c3) in enumerate(self._caps):
            sens = self._cap_sens[i]
            for k in range(k_pts):
                v = cap_terms[i * k_pts + k]
                d = cap_terms[(n_caps + i) * k_pts + k]
                hc = vmax2 - v * v
                g_rows.append([-2.0 * v * x for x in sens[k]])
                b_vals.append(-(c1 * hc + c3 * hc * hc * hc) + 2.0 * v * d)
        return g_rows, b_vals
