"""Simplex filters: switch to the backup controller when the desired action is not safe."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from rta_ablation.envs.batch import exact_rows, rows_matvec
from rta_ablation.envs.docking import LinearDynamics
from rta_ablation.envs.interface import Dynamics, FloatArray
from rta_ablation.rta.backup import StopLQR
from rta_ablation.rta.barriers import BarrierSet
from rta_ablation.rta.base import RTAResult, check_inputs
from rta_ablation.rta.batch import FilteredRows
from rta_ablation.rta.closed_loop import Controller, LinearClosedLoop


class BrakingCertificate:
    """A sufficient condition, on plain floats, that a backup trajectory stays safe.

    For a linear closed loop x' = M x with position block r and velocity block v, norm
    bounds propagate without forming the trajectory:
    ‖r_{k+1}‖ ≥ σ_min(M_rr)‖r_k‖ − ‖M_rv‖‖v_k‖, ‖r_{k+1}‖ ≤ ‖M_rr‖‖r_k‖ + ‖M_rv‖‖v_k‖ and
    ‖v_{k+1}‖ ≤ ‖M_vr‖‖r_k‖ + ‖M_vv‖‖v_k‖. If along them the speed limit
    v0 + c‖r‖_δ − ‖v‖_δ − offset stays ≥ 0, ‖v‖ stays below every velocity cap and ‖K_v‖‖v‖
    below the actuator bound (so the backup never saturates and M is the true closed loop),
    then every predicted state is safe. When it cannot tell, the filter runs its full check:
    the certificate only ever skips work, never changes a decision (tested).
    """

    def __init__(
        self,
        closed_loop: LinearClosedLoop,
        gain_v: FloatArray,
        position_index: tuple[int, ...],
        velocity_index: tuple[int, ...],
        v0: float,
        slope: float,
        delta: float,
        offset: float,
        v_max: float | None,
        u_bound: float,
    ) -> None:
        m = closed_loop.powers[1]
        p, v = list(position_index), list(velocity_index)
        norm = lambda a: float(np.linalg.norm(a, 2))  # noqa: E731
        self._rr_low = float(np.linalg.svd(m[np.ix_(p, p)], compute_uv=False).min())
        self._rr, self._rv = norm(m[np.ix_(p, p)]), norm(m[np.ix_(p, v)])
        self._vr, self._vv = norm(m[np.ix_(v, p)]), norm(m[np.ix_(v, v)])
        self._p, self._v = p, v
        self._steps = closed_loop.steps
        self._v0, self._slope, self._delta, self._offset = v0 - offset, slope, delta, offset
        self._v_cap = float("inf") if v_max is None else v_max
        # Largest speed for which −K_v v cannot reach the bounds.
        self._v_unsat = u_bound / max(norm(gain_v), 1e-300)

    def safe(self, start: FloatArray) -> bool:
        """True only if the whole backup trajectory from `start` is certainly safe."""
        if self._slope < 0.0:
            return False  # the distance bound below assumes a non-negative slope
        x = start.tolist()
        r_lo = r_hi = math.sqrt(sum(x[i] * x[i] for i in self._p))
        vel = math.sqrt(sum(x[i] * x[i] for i in self._v))
        base, slope, delta = self._v0, self._slope, self._delta
        for k in range(self._steps + 1):
            if k:
                r_lo, r_hi, vel = (
                    self._rr_low * r_lo - self._rv * vel,
                    self._rr * r_hi + self._rv * vel,
                    self._vr * r_hi + self._vv * vel,
                )
            if vel >= self._v_cap or (k < self._steps and vel > self._v_unsat):
                return False
            r = max(r_lo, 0.0)
            if base + slope * math.sqrt(r * r + delta) - math.sqrt(vel * vel + delta) < 0.0:
                return False
        return True


def _linear_step(model: Dynamics) -> tuple[FloatArray, FloatArray] | None:
    """(A, B) when `model.step(s, u)` is A s + B u for an action already within the bounds
    (then the filters skip its second clip)."""
    if isinstance(model, LinearDynamics) and type(model).step is LinearDynamics.step:
        return model.a, model.b
    return None


class _SimplexBase:
    """What the two simplex filters share: the backup, and the one-step prediction under the
    desired action that their safety checks start from."""

    memoryless = True

    def __init__(
        self,
        model: Dynamics,
        backup: Controller,
        barriers: BarrierSet,
        predict_raw: bool = False,
    ) -> None:
        self.model, self._backup, self.barriers = model, backup, barriers
        self._linear = _linear_step(model)
        if predict_raw and self._linear is None:
            raise ValueError("predict_raw needs a linear model s' = A s + B u")
        self.predict_raw = predict_raw

    def reset(self) -> None:
        """No memory between steps."""

    def backup(self, state: FloatArray) -> FloatArray:
        return self._backup(np.asarray(state, dtype=np.float64))

    def predict(self, state: FloatArray, u_desired: FloatArray) -> FloatArray:
        """The next state the safety check simulates for `u_desired` (see `OneStepPredictor`)."""
        return self._one_step(*self._inputs(state, u_desired))

    def _inputs(
        self, state: FloatArray, u_desired: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The checked state, the desired action as given and the desired action clipped."""
        s, raw = check_inputs(state, u_desired, self.model.state_dim, self.model.action_dim)
        u = np.minimum(np.maximum(raw, self.model.action_low), self.model.action_high)
        return s, raw, u

    def _one_step(self, s: FloatArray, raw: FloatArray, u: FloatArray) -> FloatArray:
        """The prediction of the next state under the desired action: `raw` (as given) with
        `predict_raw`, else `u` (clipped)."""
        if self._linear is not None:
            a, b = self._linear
            return np.asarray(a @ s + b @ (raw if self.predict_raw else u))
        return self.model.step(s, u)


class ExplicitSimplex(_SimplexBase):
    """Use the backup when the next state under the desired action leaves the safe set h ≥ 0.

    With `predict_raw` the next state is predicted with the raw desired action (A s + B u_d,
    u_d possibly outside the bounds; ACT3's monitor), otherwise with the clipped one.
    """

    name = "explicit_simplex"

    def filter(self, state: FloatArray, u_desired: FloatArray) -> RTAResult:
        s, raw, u = self._inputs(state, u_desired)
        flat = self.barriers.violated_flat
        nxt = self._one_step(s, raw, u)
        if self._linear is not None and flat is not None:
            violated = flat(nxt.tolist(), s.shape[0])
        else:
            violated = self.barriers.violated_at(nxt)
        if violated:
            return RTAResult(self._backup(s), True, backup_used=True, active_constraints=violated)
        return RTAResult(u, False)

    def batch(self) -> _SimplexRows | None:
        """The vector form (`rta.batch`) for a linear model, the docking barriers and the
        stop-LQR backup; None otherwise."""
        return _SimplexRows.build(self, None)


class ImplicitSimplex(_SimplexBase):
    """Use the backup unless the backup can recover from the state the desired action reaches.

    The desired action is simulated one step with the filter's model, then the backup for
    up to `horizon` steps. Any predicted state with a negative barrier means intervention.
    When `recovered` is given, reaching a state in it ends the check early as safe.
    `fast_check(start)` may replace the generic trajectory loop with an equivalent
    specialised one (tests check the two agree), returning None where it does not apply; a
    `certificate` may skip the check where it proves the trajectory safe. `predict_raw` as
    for `ExplicitSimplex`.
    """

    name = "implicit_simplex"

    def __init__(
        self,
        model: Dynamics,
        backup: Controller,
        barriers: BarrierSet,
        horizon: int,
        recovered: Callable[[FloatArray], bool] | None = None,
        closed_loop: LinearClosedLoop | None = None,
        fast_check: Callable[[FloatArray], tuple[str, ...] | None] | None = None,
        certificate: BrakingCertificate | None = None,
        predict_raw: bool = False,
    ) -> None:
        if horizon < 0:
            raise ValueError(f"implicit simplex horizon must be >= 0, got {horizon}")
        if closed_loop is not None and closed_loop.steps != horizon:
            raise ValueError("closed_loop must predict exactly `horizon` steps")
        super().__init__(model, backup, barriers, predict_raw)
        self.horizon, self.recovered, self.closed_loop = horizon, recovered, closed_loop
        self.fast_check = fast_check
        self.certificate = certificate

    def _unsafe(self, start: FloatArray) -> tuple[str, ...]:
        if self.certificate is not None and self.certificate.safe(start):
            return ()
        if self.fast_check is not None:
            fast = self.fast_check(start)
            if fast is not None:
                return fast
        return self.reference_check(start)

    def reference_check(self, start: FloatArray) -> tuple[str, ...]:
        """Names of the barriers violated along the backup trajectory from `start` (the
        plain definition; a `fast_check` given to the filter must agree with it)."""
        if self.closed_loop is not None and self.recovered is None:
            return self.barriers.violated(self.closed_loop.trajectory(start))
        x = start
        for k in range(self.horizon + 1):
            if k > 0:
                x = self.model.step(x, self._backup(x))
            violated = self.barriers.violated_at(x)
            if violated:
                return violated
            if self.recovered is not None and self.recovered(x):
                return ()
        return ()

    def filter(self, state: FloatArray, u_desired: FloatArray) -> RTAResult:
        s, raw, u = self._inputs(state, u_desired)
        violated = self._unsafe(self._one_step(s, raw, u))
        if violated:
            return RTAResult(self._backup(s), True, backup_used=True, active_constraints=violated)
        return RTAResult(u, False)

    def batch(self) -> _SimplexRows | None:
        """The vector form (`rta.batch`) for a linear closed loop without a `recovered`
        set, the docking barriers and the stop-LQR backup; None otherwise."""
        if self.closed_loop is None or self.recovered is not None or self.fast_check is None:
            return None
        return _SimplexRows.build(self, self.closed_loop)


class _SimplexRows:
    """A simplex filter's vector form: each row's decision and action bitwise the filter's
    own.

    The one-step prediction, the barriers (`BarrierSet.violated_rows`) and the backup
    (`StopLQR.rows`) are the scalar operations written elementwise, with the one-vector
    matrix products of `rows_matvec`. An implicit simplex checks the backup trajectory of
    the rows whose backup stays unsaturated with the stacked powers of its closed loop, as
    its `fast_check` does; rows where it saturates go through the filter itself. The
    filter's braking certificate is not used: it only ever skips a check whose answer it
    already knows (safe), so the decisions are the same.
    """

    def __init__(
        self,
        rta: ExplicitSimplex | ImplicitSimplex,
        a: FloatArray,
        b: FloatArray,
        backup: StopLQR,
        closed_loop: LinearClosedLoop | None,
    ) -> None:
        self.rta = rta
        self.a, self.b, self.backup, self.closed_loop = a, b, backup, closed_loop
        self.low, self.high = rta.model.action_low, rta.model.action_high

    @classmethod
    def build(
        cls, rta: ExplicitSimplex | ImplicitSimplex, closed_loop: LinearClosedLoop | None
    ) -> _SimplexRows | None:
        linear, backup = rta._linear, rta._backup
        if linear is None or rta.barriers.violated_flat is None or not isinstance(backup, StopLQR):
            return None
        products = [linear[0], linear[1], backup.k_v]
        if closed_loop is not None:
            products.append(closed_loop.stacked)
            if closed_loop._u_stacked is not None:
                products.append(closed_loop._u_stacked)
        if not exact_rows(products, (), 100.0):
            return None
        return cls(rta, linear[0], linear[1], backup, closed_loop)

    def filter_rows(self, states: FloatArray, u_desired: FloatArray) -> FilteredRows:
        raw = u_desired
        u = np.minimum(np.maximum(raw, self.low), self.high)
        nxt = rows_matvec(self.a, states) + rows_matvec(self.b, raw if self.rta.predict_raw else u)
        k, n = nxt.shape
        barriers = self.rta.barriers
        loop = self.closed_loop
        scalar = np.zeros(k, dtype=bool)
        if loop is None:
            violated = barriers.violated_rows(nxt[:, None, :])
        else:
            if loop._u_stacked is None:
                unsaturated = np.ones(k, dtype=bool)
            else:
                u_b = rows_matvec(loop._u_stacked, nxt)
                unsaturated = np.asarray((np.abs(u_b - loop._centre) <= loop._half).all(axis=1))
            violated = np.zeros(k, dtype=bool)
            if unsaturated.any():
                traj = rows_matvec(loop.stacked, nxt[unsaturated]).reshape(-1, loop.steps + 1, n)
                violated[unsaturated] = barriers.violated_rows(traj)
            scalar = ~unsaturated
        assert violated is not None  # `build` checked the barriers' layout
        u_actual = np.where(violated[:, None], self.backup.rows(states), u)
        intervened = violated.copy()
        for i in np.flatnonzero(scalar):
            result = self.rta.filter(states[i], raw[i])
            u_actual[i], intervened[i] = result.u_actual, result.intervened
        return FilteredRows(u_actual, intervened, np.zeros(k, dtype=bool))
