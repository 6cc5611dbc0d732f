"""Active set-invariance filters: the minimal change of the action that keeps barrier rows ≥ 0."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Literal

import numpy as np
import osqp
import scipy.sparse as sp

from rta_ablation.envs.interface import Dynamics, FloatArray, VelocityCap
from rta_ablation.rta.barriers import BarrierSet, Polynomial, SmoothSpeedLimit
from rta_ablation.rta.base import (
    ON_INFEASIBLE,
    OnInfeasible,
    RTAConfigError,
    RTAResult,
    check_inputs,
)
from rta_ablation.rta.simplex import (
    Controller,
    LinearClosedLoop,
    LinearisableDynamics,
    NonlinearClosedLoop,
)

BARRIER_MODES = ("continuous", "discrete")
BarrierMode = Literal["continuous", "discrete"]
NegativeRule = Callable[[FloatArray, FloatArray], FloatArray]

INTERVENTION_TOLERANCE = 0.01
"""An ASIF intervened when ‖u_actual − u_desired‖₂ exceeds this (action units)."""

_ROW_SLACK = 1e-12  # rows satisfied to rounding at u_desired skip the QP
_PROJECTION_SLACK = 1e-10  # a projected action may miss a row by rounding only


def _changed(u: FloatArray, u_desired: FloatArray) -> bool:
    d = u - u_desired
    return math.sqrt(float(d @ d)) > INTERVENTION_TOLERANCE


def _float_slacks(g_rows: list[list[float]], b_vals: list[float], u: list[float]) -> list[float]:
    """G u − b for rows kept as plain floats."""
    out = []
    for g, bv in zip(g_rows, b_vals, strict=True):
        value = -bv
        for gj, uj in zip(g, u, strict=True):
            value += gj * uj
        out.append(value)
    return out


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
    if prev_phi >= b - _PROJECTION_SLACK:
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
        elif bj > _PROJECTION_SLACK:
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

    def clear(self, x: list[float]) -> bool:
        """True when the state (as a list) is inside the certified box."""
        return (
            max(map(abs, x[self._vel])) <= self.velocity_bound
            and max(map(abs, x[self._pos])) <= self.position_bound
        )


def _cap_screen(
    barriers: BarrierSet,
    points: FloatArray,
    sens: FloatArray,
    a_c: FloatArray,
    b_c: FloatArray,
    u_bound: FloatArray,
) -> CapScreen | None:
    """The screen for a speed limit followed by velocity caps (the docking layout)."""
    first, rest = barriers.barriers[0], barriers.barriers[1:]
    if not rest or not isinstance(first.h, SmoothSpeedLimit):
        return None
    caps = [b.h for b in rest if isinstance(b.h, VelocityCap)]
    if len(caps) != len(rest):
        return None
    screen = CapScreen(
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


class _ASIFBase:
    """Shared QP handling of the two ASIF filters."""

    name = "asif"
    memoryless = False
    """OSQP warm-starts each solve from the previous one, and that changes the last bits of
    some solutions (measured: a few in a hundred multi-row solves), so an episode's result
    depends on the QPs solved before it."""

    def __init__(
        self,
        model: Dynamics,
        backup: Controller,
        barriers: BarrierSet,
        n_rows: int,
        on_infeasible: OnInfeasible,
    ) -> None:
        if on_infeasible not in ON_INFEASIBLE:
            raise RTAConfigError(
                f"on_infeasible must be one of {ON_INFEASIBLE}, got {on_infeasible!r}"
            )
        self.model, self._backup, self.barriers = model, backup, barriers
        self.on_infeasible = on_infeasible
        self.low, self.high = model.action_low, model.action_high
        self.qp = BoxQP(model.action_dim, n_rows, self.low, self.high)
        self.infeasible_count = 0
        self.projection_shortcut = True
        """Solve single-active-row cases in closed form (exact); False sends every
        non-skipped step to OSQP with all rows."""
        self.cap_screen: CapScreen | None = None
        self.refines = False
        """Whether `refine` changes QP solutions (the discrete barrier)."""
        self.relaxation_tries = 2
        """Violated rows tried one at a time (with the box) before OSQP."""
        self._low_list: list[float] = self.low.tolist()
        self._high_list: list[float] = self.high.tolist()
        self._scalar = model.action_dim == 1
        """One action component: every QP is an interval, solved exactly without OSQP."""
        self.refinements = 8
        """Re-linearisations of a discrete barrier condition before it counts as failed."""

    def reset(self) -> None:
        """Keeps the QP's warm start (see `memoryless`)."""

    def backup(self, state: FloatArray) -> FloatArray:
        return self._backup(np.asarray(state, dtype=np.float64))

    def predict(self, state: FloatArray, u_desired: FloatArray) -> FloatArray:
        """The filter model's next state from `state` under the clipped `u_desired` (see
        `OneStepPredictor`)."""
        s, u_d = check_inputs(state, u_desired, self.model.state_dim, self.model.action_dim)
        return self.model.step(s, np.minimum(np.maximum(u_d, self.low), self.high))

    def rows(
        self, state: FloatArray, u: FloatArray
    ) -> tuple[FloatArray, FloatArray, tuple[str, ...]]:
        """All barrier rows (G, b, row names) at `state`; `u` is the clipped desired action."""
        raise NotImplementedError

    def refine(
        self, state: FloatArray, u_desired: FloatArray, u: FloatArray, status: str
    ) -> tuple[FloatArray | None, str]:
        """Improve a QP solution (identity here; the discrete barrier re-linearises)."""
        return u, status

    def discrete_condition(self, state: FloatArray, u: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(values, targets) of an exact discrete condition values ≥ targets at action `u`
        (filters with a discrete barrier condition)."""
        raise NotImplementedError

    def discrete_rows(
        self, state: FloatArray, u: FloatArray
    ) -> tuple[FloatArray, FloatArray, tuple[str, ...]]:
        """The discrete condition linearised in the action at `u`: rows G, b, names with
        G u − b equal to values − targets at `u`."""
        raise NotImplementedError

    def _solve_rows(
        self, u_desired: FloatArray, g: FloatArray, b: FloatArray
    ) -> tuple[FloatArray | None, str]:
        """The QP for rows G u ≥ b: exactly on an interval for a scalar action, else OSQP."""
        if not self._scalar:
            return self.qp.solve(u_desired, g, b)
        u = interval_projection(
            float(u_desired[0]), g[:, 0].tolist(), b.tolist(), self._low_list[0], self._high_list[0]
        )
        if u is None:
            return None, "primal infeasible"
        return np.array([u]), "projected"

    def _refine_discrete(
        self, state: FloatArray, u_desired: FloatArray, u: FloatArray, status: str
    ) -> tuple[FloatArray | None, str]:
        """Re-solve the rows linearised at the last solution (at most `refinements` times)
        until the exact discrete condition holds; None when it never does."""
        for _ in range(self.refinements):
            values, target = self.discrete_condition(state, u)
            if np.all(values >= target - 1e-12):
                return u, status
            g, b, _ = self.discrete_rows(state, u)
            # Tighten by the current shortfall so the iteration approaches from inside.
            solved, status = self._solve_rows(u_desired, g, b + np.maximum(target - values, 0.0))
            if solved is None:
                return None, status
            u = solved
        values, target = self.discrete_condition(state, u)
        if np.all(values >= target - 1e-12):
            return u, status
        return None, "discrete barrier not met after refinement"

    def fast_filter(
        self, state: FloatArray, u_desired: FloatArray, u_clipped: FloatArray
    ) -> RTAResult | None:
        """The result from a specialised row construction, or None for the general path."""
        return None

    def _fallback(
        self,
        state: FloatArray,
        u_clipped: FloatArray,
        active: tuple[str, ...],
        status: str,
        u_desired: FloatArray | None = None,
    ) -> RTAResult:
        """The counted `on_infeasible` answer when the QP has no solution (`u_desired` is
        for filters that try again first)."""
        self.infeasible_count += 1
        if self.on_infeasible == "backup":
            return RTAResult(
                self._backup(state),
                True,
                backup_used=True,
                infeasible=True,
                active_constraints=active,
                solver_status=status,
            )
        return RTAResult(
            u_clipped, False, infeasible=True, active_constraints=active, solver_status=status
        )

    @staticmethod
    def _outcome(
        u: FloatArray, u_desired: FloatArray, active: tuple[str, ...], status: str
    ) -> RTAResult:
        intervened = _changed(u, u_desired)
        return RTAResult(
            u, intervened, active_constraints=active if intervened else (), solver_status=status
        )

    def filter(self, state: FloatArray, u_desired: FloatArray) -> RTAResult:
        s, u_d = check_inputs(state, u_desired, self.model.state_dim, self.model.action_dim)
        u_c = np.minimum(np.maximum(u_d, self.low), self.high)
        fast = self.fast_filter(s, u_d, u_c)
        if fast is not None:
            return fast
        g, b, names = self.rows(s, u_c)
        if self.projection_shortcut:
            return self._float_path(s, u_d, u_c, g.tolist(), b.tolist(), names)
        slack = g @ u_c - b
        if slack.min() >= -_ROW_SLACK:
            return RTAResult(u_c, _changed(u_c, u_d), solver_status="skipped")
        active = tuple(sorted({names[i] for i in np.flatnonzero(slack < -_ROW_SLACK)}))
        return self._solve(s, u_d, u_c, g, b, active)

    def _solve(
        self,
        s: FloatArray,
        u_d: FloatArray,
        u_c: FloatArray,
        g: FloatArray,
        b: FloatArray,
        active: tuple[str, ...],
    ) -> RTAResult:
        """OSQP on rows G u ≥ b that u_c violates (`active`: their barrier names)."""
        u, status = self.qp.solve(u_d, g, b)
        if u is not None:
            u, status = self.refine(s, u_d, u, status)
        if u is None:
            return self._fallback(s, u_c, active, status, u_d)
        return self._outcome(u, u_d, active, status)

    def _float_path(
        self,
        s: FloatArray,
        u_d: FloatArray,
        u_c: FloatArray,
        g_rows: list[list[float]],
        b_vals: list[float],
        names: tuple[str, ...],
        slacks: list[float] | None = None,
    ) -> RTAResult:
        """Skip, project in closed form, or solve, for rows kept as plain floats (`slacks`:
        their G u_c − b when already known)."""
        if slacks is None:
            slacks = _float_slacks(g_rows, b_vals, u_c.tolist())
        if min(slacks) >= -_ROW_SLACK:
            return RTAResult(u_c, _changed(u_c, u_d), solver_status="skipped")
        if len(slacks) == 1:
            active = names
        else:
            active = tuple(sorted({names[j] for j, v in enumerate(slacks) if v < -_ROW_SLACK}))
        ud = u_d.tolist()
        if self._scalar:
            g_col = [row[0] for row in g_rows]
            u1 = interval_projection(ud[0], g_col, b_vals, self._low_list[0], self._high_list[0])
            if u1 is None:
                return self._fallback(s, u_c, active, "primal infeasible", u_d)
            return self._projected(s, u_d, u_c, [u1], ud, active)
        # The QP with one violated row and the box is a relaxation of the full QP: its
        # exact solution is the full solution when it meets every other row, and no action
        # is feasible when the relaxation has none.
        violated = sorted((v, j) for j, v in enumerate(slacks) if v < -_ROW_SLACK)
        for _, j in violated[: self.relaxation_tries]:
            u = box_halfspace_projection(ud, g_rows[j], b_vals[j], self._low_list, self._high_list)
            if u is None:
                return self._fallback(s, u_c, active, "primal infeasible", u_d)
            if len(g_rows) == 1 or min(_float_slacks(g_rows, b_vals, u)) >= -_PROJECTION_SLACK:
                return self._projected(s, u_d, u_c, u, ud, active)
        return self._solve(s, u_d, u_c, np.array(g_rows), np.array(b_vals), active)

    def _projected(
        self,
        s: FloatArray,
        u_d: FloatArray,
        u_c: FloatArray,
        u: list[float],
        ud: list[float],
        active: tuple[str, ...],
    ) -> RTAResult:
        """The result for an exact closed-form solution `u` (within the bounds by
        construction), after `refine`; the change is measured on floats."""
        if self.refines:
            refined, status = self.refine(s, u_d, np.array(u), "projected")
            if refined is None:
                return self._fallback(s, u_c, active, status, u_d)
            return self._outcome(refined, u_d, active, status)
        change2 = 0.0
        for a, c in zip(u, ud, strict=True):
            change2 += (a - c) * (a - c)
        intervened = math.sqrt(change2) > INTERVENTION_TOLERANCE
        return RTAResult(
            np.array(u),
            intervened,
            active_constraints=active if intervened else (),
            solver_status="projected",
        )


class ExplicitASIF(_ASIFBase):
    """ASIF on the explicit safe set h ≥ 0.

    `barrier="continuous"`: ∇h(s)·(A_c s + B_c u) + α(h(s)) ≥ 0 (Δt not used).
    `barrier="discrete"`: h(s') ≥ h(s) − min(α(h(s))·Δt, h(s)) with h(s') linearised at the
    predicted s̄' = step(s, u_d): ∇h(s̄')·B (u − u_d) + h(s̄') ≥ …; the QP is then solved
    again linearised at its own solution (at most `refinements` times) until the exact
    discrete condition holds, so the discrete plant stays in h ≥ 0.
    `negative_rule(h, alpha_h)` replaces α(h) where h < 0 (the act3 profile: 10·α − 0.01).
    `a_c` and `b_c` (the continuous linear model) are needed by the continuous barrier only;
    a nonlinear plant passes None with `barrier="discrete"`.

    For the docking layout with the continuous barrier, the rows are built on plain floats;
    where `cap_screen` proves the velocity caps cannot bind, only the speed-limit row is
    kept and the QP (one row and the box) is solved in closed form.
    """

    name = "explicit_asif"

    def __init__(
        self,
        model: Dynamics,
        a_c: FloatArray | None,
        b_c: FloatArray | None,
        b_d: FloatArray,
        backup: Controller,
        barriers: BarrierSet,
        on_infeasible: OnInfeasible = "backup",
        barrier: BarrierMode = "continuous",
        negative_rule: NegativeRule | None = None,
        refinements: int = 8,
    ) -> None:
        if barrier not in BARRIER_MODES:
            raise RTAConfigError(f"barrier must be one of {BARRIER_MODES}, got {barrier!r}")
        if barrier == "continuous" and (a_c is None or b_c is None):
            raise RTAConfigError(
                "the continuous barrier needs the continuous model a_c, b_c; use "
                "barrier='discrete' for a plant without one"
            )
        super().__init__(model, backup, barriers, len(barriers), on_infeasible)
        self.a_c, self.b_c, self.b_d = a_c, b_c, b_d
        self.barrier_mode = barrier
        self.refines = barrier == "discrete"
        self.negative_rule = negative_rule
        # Nonzeros of each row of B_c: a thrust moves only the velocity components.
        self._bc_nonzero: list[list[tuple[int, float]]] = (
            [[(j, float(v)) for j, v in enumerate(row) if v != 0.0] for row in b_c]
            if b_c is not None
            else []
        )
        self.refinements = refinements
        if a_c is not None and b_c is not None and barrier == "continuous":
            eye = np.eye(a_c.shape[0])[None]
            bound = np.maximum(np.abs(self.low), np.abs(self.high))
            self.cap_screen = _cap_screen(barriers, eye, eye, a_c, b_c, bound)
        self._speed_names = barriers.names[:1]
        first = barriers.barriers[0]
        self._bc_pos: list[tuple[int, int, float]] = []
        self._bc_vel: list[tuple[int, int, float]] = []
        self._speed: (
            tuple[tuple[int, ...], tuple[int, ...], float, float, float, float, float] | None
        ) = None
        # The float rows: a speed limit followed by velocity caps only (the docking layout).
        self._caps: list[tuple[int, float, float, float]] | None = None
        rest = barriers.barriers[1:]
        if (
            b_c is not None
            and isinstance(first.h, SmoothSpeedLimit)
            and all(isinstance(b.h, VelocityCap) for b in rest)
        ):
            self._caps = [
                (b.h.index, b.h.v_max**2, b.alpha.linear, b.alpha.cubic)
                for b in rest
                if isinstance(b.h, VelocityCap)
            ]
            sl = first.h
            p_idx, v_idx = sl.position_index, sl.velocity_index
            self._bc_pos = [(i, j, bij) for i in p_idx for j, bij in self._bc_nonzero[i]]
            self._bc_vel = [(i, j, bij) for i in v_idx for j, bij in self._bc_nonzero[i]]
            self._speed = (
                p_idx,
                v_idx,
                sl.v0 - sl.offset,
                sl.slope,
                sl.delta,
                first.alpha.linear,
                first.alpha.cubic,
            )

    def fast_filter(
        self, state: FloatArray, u_desired: FloatArray, u_clipped: FloatArray
    ) -> RTAResult | None:
        if self.barrier_mode != "continuous" or self._caps is None:
            return None
        if not self.projection_shortcut:
            return None
        x = state.tolist()
        screened = self.cap_screen is not None and self.cap_screen.clear(x)
        assert self.a_c is not None  # the float rows exist for the continuous barrier only
        if screened:
            g_row, b_val = self._speed_row(x, (self.a_c @ state).tolist())
            slack = -b_val
            for gj, uj in zip(g_row, u_clipped.tolist(), strict=True):
                slack += gj * uj
            if slack >= -_ROW_SLACK:
                return RTAResult(u_clipped, _changed(u_clipped, u_desired), solver_status="skipped")
            return self._float_path(
                state, u_desired, u_clipped, [g_row], [b_val], self._speed_names, [slack]
            )
        g_rows, b_vals = self._float_rows(state, x)
        return self._float_path(state, u_desired, u_clipped, g_rows, b_vals, self.barriers.names)

    def _speed_row(self, x: list[float], drift: list[float]) -> tuple[list[float], float]:
        """The speed limit's continuous row (g, b) on plain floats (`x` the state, `drift`
        A_c s): ∇h has the parts slope·r/‖r‖_δ and −v/‖v‖_δ, so g = ∇hᵀ B_c and
        b = −α(h) − ∇h·A_c s."""
        assert self._speed is not None
        pos, vel, base, slope, delta, lin, cub = self._speed
        rr = rd = vv = vd = 0.0
        for i in pos:
            c = x[i]
            rr += c * c
            rd += c * drift[i]
        for i in vel:
            c = x[i]
            vv += c * c
            vd += c * drift[i]
        nr, nv = math.sqrt(rr + delta), math.sqrt(vv + delta)
        h = base + slope * nr - nv
        alpha = lin * h + cub * h * h * h
        if self.negative_rule is not None and h < 0.0:
            alpha = float(self.negative_rule(np.array([h]), np.array([alpha]))[0])
        wr = slope / nr if nr > 0.0 else 0.0
        wv = -1.0 / nv if nv > 0.0 else 0.0
        row = [0.0] * self.model.action_dim
        for i, j, bij in self._bc_pos:
            row[j] += wr * x[i] * bij
        for i, j, bij in self._bc_vel:
            row[j] += wv * x[i] * bij
        return row, -alpha - wr * rd - wv * vd

    def _discrete_target(self, state: FloatArray) -> FloatArray:
        h_now = self.barriers.values(state[None, :])[:, 0]
        decrease = np.minimum(
            self.barriers.alphas(h_now[:, None])[:, 0] * self.model.dt, np.maximum(h_now, 0.0)
        )
        return np.asarray(h_now - decrease)

    def refine(
        self, state: FloatArray, u_desired: FloatArray, u: FloatArray, status: str
    ) -> tuple[FloatArray | None, str]:
        if self.barrier_mode != "discrete":
            return u, status
        return self._refine_discrete(state, u_desired, u, status)

    def discrete_condition(self, state: FloatArray, u: FloatArray) -> tuple[FloatArray, FloatArray]:
        h_next = self.barriers.values(self.model.step(state, u)[None, :])[:, 0]
        return h_next, self._discrete_target(state)

    def rows(
        self, state: FloatArray, u: FloatArray
    ) -> tuple[FloatArray, FloatArray, tuple[str, ...]]:
        if self.barrier_mode == "discrete":
            return self.discrete_rows(state, u)
        if self._caps is not None:
            g_rows, b_vals = self._float_rows(state, state.tolist())
            return np.array(g_rows), np.array(b_vals), self.barriers.names
        assert self.a_c is not None and self.b_c is not None  # checked at construction
        h, grad = self.barriers.evaluate_at(state)  # (c,), (c, n)
        alpha = self.barriers.alphas(h[:, None])[:, 0]
        if self.negative_rule is not None:
            alpha = np.where(h < 0.0, self.negative_rule(h, alpha), alpha)
        g = grad @ self.b_c
        b = -alpha - grad @ (self.a_c @ state)
        return g, b, self.barriers.names

    def _float_rows(
        self, state: FloatArray, x: list[float]
    ) -> tuple[list[list[float]], list[float]]:
        """The continuous rows (G, b) of the speed limit and the velocity caps as lists, on
        plain floats (a few dozen multiplications: cheaper than the NumPy calls they
        replace); `x` is `state` as a list. A cap h = v_max² − v_i² has ∇h = −2v_i e_i."""
        assert self._caps is not None and self.a_c is not None
        drift = (self.a_c @ state).tolist()
        g_row, b_val = self._speed_row(x, drift)
        g_rows, b_vals = [g_row], [b_val]
        m = self.model.action_dim
        for i, vmax2, a1, a3 in self._caps:
            v = x[i]
            h = vmax2 - v * v
            alpha = a1 * h + a3 * h * h * h
            if self.negative_rule is not None and h < 0.0:
                alpha = float(self.negative_rule(np.array([h]), np.array([alpha]))[0])
            row = [0.0] * m
            for j, bij in self._bc_nonzero[i]:
                row[j] = -2.0 * v * bij
            g_rows.append(row)
            b_vals.append(-alpha + 2.0 * v * drift[i])
        return g_rows, b_vals

    def discrete_rows(
        self, state: FloatArray, u: FloatArray
    ) -> tuple[FloatArray, FloatArray, tuple[str, ...]]:
        nxt = self.model.step(state, u)[None, :]
        h_next, grad = self.barriers.evaluate_at(nxt[0])
        g = grad @ self.b_d
        b = self._discrete_target(state) - h_next + g @ u
        return g, b, self.barriers.names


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


class ImplicitASIF(_ASIFBase):
    """ASIF on the implicit safe set of the backup trajectory.

    φ_0 = s, φ_k = step(φ_{k−1}, u_b(φ_{k−1})) for k = 1..horizon; with S_k the k-th power of
    the closed loop's Jacobian (the unsaturated backup), one row per barrier c and point k:
    ∇h_c(φ_k)·S_k·(A_c s + B_c u) + α_c(h_c(φ_k)) ≥ 0.
    """

    name = "implicit_asif"

    def __init__(
        self,
        model: Dynamics,
        a_c: FloatArray,
        b_c: FloatArray,
        closed_loop: LinearClosedLoop,
        backup: Controller,
        barriers: BarrierSet,
        on_infeasible: OnInfeasible = "backup",
    ) -> None:
        points = closed_loop.steps + 1
        super().__init__(model, backup, barriers, len(barriers) * points, on_infeasible)
        self.closed_loop = closed_loop
        self.a_c, self.b_c = a_c, b_c
        self.sk_b = np.einsum("kij,jm->kim", closed_loop.powers, b_c)  # (K, n, m)
        self.sk = closed_loop.powers
        self._names = tuple(name for name in barriers.names for _ in range(points))
        self._speed_names = self._names[:points]
        self.kernel = _trajectory_kernel(closed_loop, self.sk_b, a_c, barriers)
        if self.kernel is not None:
            bound = np.maximum(np.abs(self.low), np.abs(self.high))
            self.cap_screen = _cap_screen(
                barriers, closed_loop.powers, closed_loop.powers, a_c, b_c, bound
            )

    def fast_filter(
        self, state: FloatArray, u_desired: FloatArray, u_clipped: FloatArray
    ) -> RTAResult | None:
        """The row kernel's rows while the backup is unsaturated, without the caps where
        `cap_screen` (bounding the unsaturated trajectory M^k s) proves they cannot bind."""
        kernel = self.kernel
        if kernel is None or not self.projection_shortcut:
            return None
        if not self.closed_loop.unsaturated(state):
            return None
        if self.cap_screen is None or not self.cap_screen.clear(state.tolist()):
            g_rows, b_vals = kernel.float_rows(state, caps=True)
            return self._float_path(state, u_desired, u_clipped, g_rows, b_vals, self._names)
        slacks, parts = kernel.speed_slacks(state, u_clipped)
        if min(slacks) >= -_ROW_SLACK:
            return RTAResult(u_clipped, _changed(u_clipped, u_desired), solver_status="skipped")
        g_rows, b_vals = kernel.speed_rows(parts)
        return self._float_path(
            state, u_desired, u_clipped, g_rows, b_vals, self._speed_names, slacks
        )

    def rows(
        self, state: FloatArray, u: FloatArray
    ) -> tuple[FloatArray, FloatArray, tuple[str, ...]]:
        if self.kernel is not None:
            fast = self.kernel.rows(state)
            if fast is not None:
                return fast[0], fast[1], self._names
        traj = self.closed_loop.trajectory(state)  # (K, n)
        h, grad = self.barriers.evaluate(traj)  # (c, K), (c, K, n)
        drift = self.sk @ (self.a_c @ state)  # S_k A_c s: (K, n)
        g = np.matmul(grad[:, :, None, :], self.sk_b).reshape(-1, self.model.action_dim)
        b = (-self.barriers.alphas(h) - (grad * drift).sum(axis=2)).ravel()
        return g, b, self._names


def _trajectory_kernel(
    closed_loop: LinearClosedLoop, sk_b: FloatArray, a_c: FloatArray, barriers: BarrierSet
) -> TrajectoryRowKernel | None:
    """The row kernel when the barriers are one speed limit followed by velocity caps."""
    first, rest = barriers.barriers[0], barriers.barriers[1:]
    if not isinstance(first.h, SmoothSpeedLimit) or not all(
        isinstance(b.h, VelocityCap) for b in rest
    ):
        return None
    caps = [b.h for b in rest if isinstance(b.h, VelocityCap)]
    return TrajectoryRowKernel(
        closed_loop, sk_b, a_c, first.h, first.alpha, caps, [b.alpha for b in rest]
    )


class DiscreteImplicitASIF(_ASIFBase):
    """ASIF on the implicit safe set of a discrete-time (possibly nonlinear) plant.

    The action must reach a state from which the backup recovers: with φ_0 = step(s, u) and
    φ_{k+1} = step(φ_k, u_b(φ_k)) for k < horizon, every admissible barrier must hold at
    every φ_k, and every `terminal` barrier (a set the backup keeps invariant) at φ_horizon.
    These values are nonlinear in u; the rows are their linearisation at the clipped desired
    action, h(φ_k) + ∇h(φ_k)·S_k·B·(u − ū) ≥ 0 with B = ∂step/∂u at (s, ū) and S_k the
    closed loop's sensitivities, and a QP solution is re-linearised at itself (at most
    `refinements` times) until the exact condition holds; otherwise the QP counts as
    infeasible and `on_infeasible` decides.

    With the backup fallback the condition is recursively feasible: if the action taken at
    the previous step met it, the backup action meets it now (its trajectory is the previous
    one shifted by a step, ending inside the terminal set, which the backup keeps). So a QP
    found infeasible when linearised at the desired action is linearised again at the backup
    action (and refined from its solution); when even that fails, the backup action itself
    is returned, as it meets the exact condition. Only when the backup action does not meet
    it (a start outside the implicit safe set) does `on_infeasible` apply.
    """

    name = "implicit_asif"

    def __init__(
        self,
        model: LinearisableDynamics,
        closed_loop: NonlinearClosedLoop,
        backup: Controller,
        barriers: BarrierSet,
        terminal: BarrierSet | None = None,
        on_infeasible: OnInfeasible = "backup",
    ) -> None:
        points = closed_loop.steps + 1
        n_terminal = len(terminal) if terminal is not None else 0
        super().__init__(
            model, backup, barriers, len(barriers) * points + n_terminal, on_infeasible
        )
        self.closed_loop, self.terminal = closed_loop, terminal
        self.horizon = closed_loop.steps
        self.refines = True
        self._jacobians = model.jacobians
        self._names = tuple(name for name in barriers.names for _ in range(points)) + (
            terminal.names if terminal is not None else ()
        )

    def discrete_condition(self, state: FloatArray, u: FloatArray) -> tuple[FloatArray, FloatArray]:
        traj = self.closed_loop.trajectory(self.model.step(state, u))
        values = self.barriers.values(traj).ravel()
        if self.terminal is not None:
            values = np.concatenate([values, self.terminal.values_at(traj[-1])])
        return values, np.zeros(values.shape[0])

    def fast_filter(
        self, state: FloatArray, u_desired: FloatArray, u_clipped: FloatArray
    ) -> RTAResult | None:
        """The skip test on the exact condition, without the sensitivities."""
        values, _ = self.discrete_condition(state, u_clipped)
        if values.min() >= -_ROW_SLACK:
            return RTAResult(u_clipped, _changed(u_clipped, u_desired), solver_status="skipped")
        return None

    def discrete_rows(
        self, state: FloatArray, u: FloatArray
    ) -> tuple[FloatArray, FloatArray, tuple[str, ...]]:
        _, b_u = self._jacobians(state, u)
        traj, sens = self.closed_loop.sensitivities(self.model.step(state, u))
        du = sens @ b_u  # ∂φ_k/∂u: (K, n, m)
        h, grad = self.barriers.evaluate(traj)  # (c, K), (c, K, n)
        g = np.einsum("ckn,knm->ckm", grad, du).reshape(-1, self.model.action_dim)
        values = h.ravel()
        if self.terminal is not None:
            h_t, grad_t = self.terminal.evaluate_at(traj[-1])
            g = np.concatenate([g, grad_t @ du[-1]])
            values = np.concatenate([values, h_t])
        return g, g @ u - values, self._names

    def rows(
        self, state: FloatArray, u: FloatArray
    ) -> tuple[FloatArray, FloatArray, tuple[str, ...]]:
        return self.discrete_rows(state, u)

    def _fallback(
        self,
        state: FloatArray,
        u_clipped: FloatArray,
        active: tuple[str, ...],
        status: str,
        u_desired: FloatArray | None = None,
    ) -> RTAResult:
        u_d = u_clipped if u_desired is None else u_desired
        anchor = self._backup(state)
        values, target = self.discrete_condition(state, anchor)
        if not np.all(values >= target - 1e-12):
            return super()._fallback(state, u_clipped, active, status, u_desired)
        g, b, _ = self.discrete_rows(state, anchor)
        solved, status = self._solve_rows(u_d, g, b)
        if solved is not None:
            refined, status = self._refine_discrete(state, u_d, solved, status)
            if refined is not None:
                return self._outcome(refined, u_d, active, status)
        return RTAResult(
            anchor,
            True,
            backup_used=True,
            active_constraints=active,
            solver_status="backup meets the condition",
        )

    def refine(
        self, state: FloatArray, u_desired: FloatArray, u: FloatArray, status: str
    ) -> tuple[FloatArray | None, str]:
        return self._refine_discrete(state, u_desired, u, status)
