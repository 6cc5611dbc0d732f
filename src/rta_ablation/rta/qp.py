"""The ASIF filters' QPs: min ½‖u − u_d‖² in a box under rows G u ≥ b, exact or by OSQP."""

from __future__ import annotations

from typing import Any

import numpy as np
import osqp
import scipy.sparse as sp

from rta_ablation.envs.interface import FloatArray

PROJECTION_SLACK = 1e-10
"""A projected action may miss a row by rounding only (row units)."""


def box_halfspace_projection(
    u_desired: list[float], g: list[float], b: float, low: list[float], high: list[float]
) -> list[float] | None:
    """argmin ½‖u − u_d‖² over low ≤ u ≤ high and g·u ≥ b, exactly; None when that set is
    empty.

    With a multiplier λ ≥ 0 for the row, the minimiser over the box is
    u(λ) = clip(u_d + λ·g), and φ(λ) = g·u(λ) is continuous, non-decreasing and linear
    between the breakpoints where a component reaches a bound. The optimum is u(0) when
    φ(0) ≥ b, otherwise u(λ*) with φ(λ*) = b, found on its linear piece; when even φ at the
    last breakpoint (every moving component at its bound) is short of b, no action in the
    box satisfies the row.
    """
    m = len(u_desired)

    def at(lam: float) -> list[float]:
        return [min(max(u_desired[j] + lam * g[j], low[j]), high[j]) for j in range(m)]

    def phi(u: list[float]) -> float:
        total = 0.0
        for gj, uj in zip(g, u, strict=True):
            total += gj * uj
        return total

    u = at(0.0)
    prev_lam, prev_phi = 0.0, phi(u)
    if prev_phi >= b:
        return u
    # The usual case: the projection onto the row's boundary lies in the box, so no
    # component is clipped at its multiplier and it is u(λ*) itself.
    norm2 = sum(gj * gj for gj in g)
    if norm2 > 0.0:
        lam = (b - phi(u_desired)) / norm2
        plain = [ud + lam * gj for ud, gj in zip(u_desired, g, strict=True)]
        if lam > 0.0 and all(lo <= uj <= hi for uj, lo, hi in zip(plain, low, high, strict=True)):
            return plain
    breaks = sorted(
        {
            t
            for gj, ud, lo, hi in zip(g, u_desired, low, high, strict=True)
            if gj != 0.0
            for t in ((lo - ud) / gj, (hi - ud) / gj)
            if t > 0.0
        }
    )
    for lam in breaks:
        u = at(lam)
        value = phi(u)
        if value >= b:
            return at(prev_lam + (b - prev_phi) * (lam - prev_lam) / (value - prev_phi))
        prev_lam, prev_phi = lam, value
    if prev_phi >= b - PROJECTION_SLACK:
        return u
    return None


def interval_projection(
    u_desired: float, g: list[float], b: list[float], low: float, high: float
) -> float | None:
    """argmin |u − u_d| over low ≤ u ≤ high and g_j·u ≥ b_j for a scalar u, exactly; None
    when that set is empty.

    In one dimension every row bounds u from one side (g_j > 0: u ≥ b_j/g_j; g_j < 0:
    u ≤ b_j/g_j; g_j = 0: it holds for every u or none), so the feasible set is an interval
    and the solution is u_d clipped to it.
    """
    lo, hi = low, high
    for gj, bj in zip(g, b, strict=True):
        if gj > 0.0:
            lo = max(lo, bj / gj)
        elif gj < 0.0:
            hi = min(hi, bj / gj)
        elif bj > PROJECTION_SLACK:
            return None
    if lo > hi:
        return None
    return min(max(u_desired, lo), hi)


class BoxQP:
    """min ½‖u − u_d‖² s.t. low ≤ u ≤ high and G u ≥ b, set up once in OSQP and updated.

    The constraint matrix [I; G] keeps a dense pattern for G so that each step only
    updates its values; OSQP warm-starts from the previous solution.

    A BoxQP pickles (for a training's checkpoint) although OSQP's workspace does not: it
    keeps the data of every solve since its setup (q, the values of A and the lower
    bounds: `_LOG_WIDTH` floats a solve), and unpickling sets the solver up again and
    replays those solves in order. OSQP's state after a solve (its iterates, its adapted
    step size) depends on every solve before, and replaying them is the only way through
    its API to that state bit for bit; a replay costs about a solve's time each.
    """

    _CHUNK = 4096
    """Rows added to the solve log at a time."""

    def __init__(
        self, n_u: int, n_rows: int, low: FloatArray, high: FloatArray, eps: float = 1e-10
    ) -> None:
        self._setup_args = (n_u, n_rows, low.copy(), high.copy(), eps)
        self._log = np.empty((0, n_u + n_u * (n_rows + 1) + n_u + n_rows))
        self._logged = 0
        self.n_u, self.n_rows = n_u, n_rows
        self.low, self.high = low, high
        # CSC layout: column j holds row j (identity) then rows n_u .. n_u + n_rows − 1 (G).
        indices = np.concatenate(
            [np.concatenate([[j], n_u + np.arange(n_rows)]) for j in range(n_u)]
        )
        indptr = np.arange(n_u + 1) * (n_rows + 1)
        data = np.ones(n_u * (n_rows + 1))
        a = sp.csc_matrix((data, indices, indptr), shape=(n_u + n_rows, n_u))
        self._ones = np.ones((n_u, 1))
        self._upper = np.concatenate([high, np.full(n_rows, np.inf)])
        self.solver = osqp.OSQP()
        self.solver.setup(
            P=sp.csc_matrix(np.eye(n_u)),
            q=np.zeros(n_u),
            A=a,
            l=np.concatenate([low, np.zeros(n_rows)]),
            u=self._upper,
            eps_abs=eps,
            eps_rel=eps,
            eps_prim_inf=1e-7,
            eps_dual_inf=1e-7,
            max_iter=20000,
            polishing=True,
            verbose=False,
            warm_starting=True,
        )
        self._solved = osqp.SolverStatus.OSQP_SOLVED
        self._free = np.full(n_rows, -float(self.solver.constant("OSQP_INFTY")))
        # The compiled solver behind osqp.OSQP: updating and solving through it directly
        # skips the Python wrapper's per-call bookkeeping (derivative caches, a results
        # namespace), about half the cost of a small solve. Same solver, same numbers
        # (tests compare both paths); the wrapper is used when it is not there.
        ext: Any = getattr(self.solver, "_solver", None)
        needed = ("update_data_vec", "update_data_mat", "solve", "info", "solution")
        self.direct = ext is not None and all(hasattr(ext, name) for name in needed)
        self._ext: Any = ext

    def solve(
        self, u_desired: FloatArray, g: FloatArray, b: FloatArray
    ) -> tuple[FloatArray | None, str]:
        """Solution (None when not solved) and the solver's status text.

        `g` may have fewer rows than the problem was set up with: the missing rows are left
        unconstrained (zero coefficients, no lower bound), so one setup serves row sets
        from which provably inactive rows were dropped.
        """
        missing = self.n_rows - g.shape[0]
        if missing:
            g = np.concatenate([g, np.zeros((missing, self.n_u))])
            b = np.concatenate([b, self._free[:missing]])
        ax = np.hstack([self._ones, g.T]).ravel()
        lower = np.concatenate([self.low, b])
        q = -u_desired
        self._record(q, ax, lower)
        info, x = self._solve_data(q, ax, lower)
        if info.status_val != self._solved or x is None:
            return None, str(info.status)
        return np.minimum(np.maximum(x, self.low), self.high), str(info.status)

    def _solve_data(self, q: FloatArray, ax: FloatArray, lower: FloatArray) -> tuple[Any, Any]:
        # The upper bounds never change: only q, the values of G and the lower bounds move.
        if self.direct:
            ext = self._ext
            ext.update_data_vec(q=q, l=lower, u=None)
            ext.update_data_mat(P_x=None, P_i=None, A_x=ax, A_i=None)
            ext.solve()
            return ext.info, ext.solution.x
        self.solver.update(q=q, Ax=ax, l=lower)
        res = self.solver.solve(raise_error=False)
        return res.info, res.x

    def _record(self, q: FloatArray, ax: FloatArray, lower: FloatArray) -> None:
        if self._logged == len(self._log):
            grown = np.empty((len(self._log) + self._CHUNK, self._log.shape[1]))
            grown[: self._logged] = self._log[: self._logged]
            self._log = grown
        row = self._log[self._logged]
        n_q, n_ax = len(q), len(ax)
        row[:n_q], row[n_q : n_q + n_ax], row[n_q + n_ax :] = q, ax, lower
        self._logged += 1

    @property
    def solves(self) -> int:
        """Solves since the setup (those a pickled copy replays)."""
        return self._logged

    def __getstate__(self) -> dict[str, Any]:
        return {"setup": self._setup_args, "log": self._log[: self._logged].copy()}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(*state["setup"])  # type: ignore[misc]
        n_q, n_ax = self.n_u, self.n_u * (self.n_rows + 1)
        for row in state["log"]:
            q, ax, lower = row[:n_q], row[n_q : n_q + n_ax], row[n_q + n_ax :]
            self._record(q, ax, lower)
            self._solve_data(q.copy(), ax.copy(), lower.copy())
