"""Active set-invariance filters: the minimal change of the action that keeps barrier rows ≥ 0."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, Literal, cast

import numpy as np

from rta_ablation.envs.interface import Dynamics, FloatArray, VelocityCap
from rta_ablation.rta.barriers import BarrierSet, SmoothSpeedLimit
from rta_ablation.rta.base import (
    ON_INFEASIBLE,
    OnInfeasible,
    RTAConfigError,
    RTAResult,
    check_inputs,
)
from rta_ablation.rta.batch import FilterBatch, WouldChangeState
from rta_ablation.rta.cap_screen import CapScreen
from rta_ablation.rta.closed_loop import (
    Controller,
    LinearClosedLoop,
    LinearisableDynamics,
    NonlinearClosedLoop,
)
from rta_ablation.rta.qp import (
    PROJECTION_SLACK,
    BoxQP,
    box_halfspace_projection,
    interval_projection,
)
from rta_ablation.rta.row_kernel import TrajectoryRowKernel

BARRIER_MODES = ("continuous", "discrete")
BarrierMode = Literal["continuous", "discrete"]
NegativeRule = Callable[[FloatArray, FloatArray], FloatArray]

INTERVENTION_TOLERANCE = 0.01
"""An ASIF intervened when ‖u_actual − u_desired‖₂ exceeds this (action units)."""

_ROW_SLACK = 1e-12  # rows satisfied to rounding at u_desired skip the QP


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


class _HeldSolver:
    """The QP solver's place while an ASIF's memory is held: a solve raises instead."""

    def solve(self, *args: Any) -> Any:
        raise WouldChangeState("the step solves a QP with OSQP (its warm start is memory)")


class _ASIFBase:
    """Shared QP handling of the ASIF filters."""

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

    def batch(self) -> FilterBatch | None:
        """The vector form (`rta.batch`; `rta.asif_rows.ASIFRows`) where the filter takes
        its docking fast path; None otherwise."""
        from rta_ablation.rta.asif_rows import ASIFRows

        return ASIFRows.build(self)

    @contextmanager
    def state_held(self) -> Iterator[None]:
        """Within it, a step that would solve its QP with OSQP raises `WouldChangeState`
        first (`rta.batch.StateGuarded`): the solver's warm start is the filter's only
        memory, and the skipped and closed-form steps never touch it."""
        qp = self.qp
        self.qp = cast(BoxQP, _HeldSolver())
        try:
            yield
        finally:
            self.qp = qp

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
        u_desired: FloatArray,
    ) -> RTAResult:
        """The answer when the QP has no solution: `_recover`'s where it has one, else the
        counted `on_infeasible` answer."""
        recovered = self._recover(state, u_desired, active)
        if recovered is not None:
            return recovered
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

    def _recover(
        self, state: FloatArray, u_desired: FloatArray, active: tuple[str, ...]
    ) -> RTAResult | None:
        """An answer found another way before the QP counts as infeasible (None: no other
        way; the discrete implicit ASIF tries again from the backup action)."""
        return None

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
            if len(g_rows) == 1 or min(_float_slacks(g_rows, b_vals, u)) >= -PROJECTION_SLACK:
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
            self.cap_screen = CapScreen.for_barriers(barriers, eye, eye, a_c, b_c, bound)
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
        self.kernel = TrajectoryRowKernel.for_barriers(closed_loop, self.sk_b, a_c, barriers)
        if self.kernel is not None:
            bound = np.maximum(np.abs(self.low), np.abs(self.high))
            self.cap_screen = CapScreen.for_barriers(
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

    def _recover(
        self, state: FloatArray, u_desired: FloatArray, active: tuple[str, ...]
    ) -> RTAResult | None:
        """The QP linearised at the backup action (refined from its solution), or the backup
        action itself, when it meets the exact condition (see the class docstring)."""
        anchor = self._backup(state)
        values, target = self.discrete_condition(state, anchor)
        if not np.all(values >= target - 1e-12):
            return None
        g, b, _ = self.discrete_rows(state, anchor)
        solved, status = self._solve_rows(u_desired, g, b)
        if solved is not None:
            refined, status = self._refine_discrete(state, u_desired, solved, status)
            if refined is not None:
                return self._outcome(refined, u_desired, active, status)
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
