"""The ASIFs' vector form on the docking layout: the steps decided without OSQP, as arrays.

On the docking barriers (a speed limit followed by velocity caps) nearly every ASIF step
is decided before any solver is needed: the clipped desired action already meets every
row ("skipped"), or the QP with the most violated row and the action box has its closed
form and that point meets the other rows ("projected"). `ASIFRows` computes both for all
rows at once, with the scalar code's arithmetic written elementwise in its order (the
one-vector products of `rows_matvec` and `stacked_matvec`), so each of these rows is
bitwise what `filter` gives. Every other row (a saturating backup, a state outside the
velocity-cap screen, a projection on its breakpoints, a second relaxation, OSQP) goes
through `filter` itself, as `rta.batch.OrderedRows` gives it: the rows it decides never
touch the solver, so only those rows can need the filter's memory.
"""

from __future__ import annotations

import numpy as np

from rta_ablation.envs.batch import BoolArray, exact_rows, rows_dot, rows_matvec
from rta_ablation.envs.interface import FloatArray
from rta_ablation.rta.asif import _ROW_SLACK, INTERVENTION_TOLERANCE, ExplicitASIF, ImplicitASIF
from rta_ablation.rta.batch import FilteredRows, OrderedRows, Presolved, filter_left
from rta_ablation.rta.qp import PROJECTION_SLACK


def stacked_matvec(matrices: FloatArray, rows: FloatArray) -> FloatArray:
    """`matrices[i] @ rows[i]` for each i (k × p × n and k × n): array (k × p), each row
    NumPy's one-vector product (`exact_stacked` checks it)."""
    return np.matmul(np.ascontiguousarray(matrices), np.ascontiguousarray(rows)[:, :, None])[
        :, :, 0
    ]


def row_times_matrix(rows: FloatArray, matrix: FloatArray) -> FloatArray:
    """`x @ matrix` for each row x of `rows` (k × n): array (k × p), each row NumPy's
    vector-matrix product (`exact_stacked` checks it)."""
    return np.matmul(np.ascontiguousarray(rows)[:, None, :], matrix)[:, 0, :]


def exact_stacked(shapes: list[tuple[int, int]], vector_matrix: list[FloatArray]) -> bool:
    """Whether `stacked_matvec` on matrices of each shape (p, n) and `row_times_matrix`
    with each matrix give bitwise the one-vector products on 64 random rows."""
    rng = np.random.default_rng(0xA51F)
    for p, n in shapes:
        mats, rows = rng.normal(size=(64, p, n)) * 10.0, rng.normal(size=(64, n)) * 10.0
        expected = np.array([m @ x for m, x in zip(mats, rows, strict=True)])
        if not np.array_equal(stacked_matvec(mats, rows), expected):
            return False
    for matrix in vector_matrix:
        rows = rng.normal(size=(64, matrix.shape[0])) * 10.0
        if not np.array_equal(row_times_matrix(rows, matrix), np.array([x @ matrix for x in rows])):
            return False
    return True


def _sequential_dot(g: FloatArray, u: FloatArray, start: FloatArray | float) -> FloatArray:
    """start + g_0·u_0 + g_1·u_1 + … per row, added left to right (the scalar loops)."""
    total = start + g[..., 0] * u[..., 0]
    for j in range(1, g.shape[-1]):
        total = total + g[..., j] * u[..., j]
    return total


class ASIFRows(OrderedRows):
    """An ASIF's vector form on the docking layout (see the module's text)."""

    def __init__(self, rta: ExplicitASIF | ImplicitASIF) -> None:
        super().__init__(rta)
        self.asif = rta
        self.low, self.high = rta.low, rta.high

    @classmethod
    def build(cls, rta: object) -> ASIFRows | None:
        """The vector form of an explicit or implicit ASIF where it takes its docking fast
        path (continuous barrier, the speed limit and velocity caps, the cap screen); None
        otherwise (another filter or set-up)."""
        if not isinstance(rta, (ExplicitASIF, ImplicitASIF)):
            return None
        if not rta.projection_shortcut or rta.cap_screen is None:
            return None
        m = rta.model.action_dim
        if m < 2:
            return None
        if isinstance(rta, ExplicitASIF):
            if rta.barrier_mode != "continuous" or rta._caps is None or rta.a_c is None:
                return None
            if not exact_rows([rta.a_c], (m,), 100.0):
                return None
            return _ExplicitRows(rta)
        kernel = rta.kernel
        loop = rta.closed_loop
        if kernel is None:
            return None
        products = [kernel._quad] + ([loop._u_stacked] if loop._u_stacked is not None else [])
        n, points = kernel._n, kernel._k
        if not exact_rows(products, (m,), 100.0) or not exact_stacked(
            [(4 * points, n), (2 * points, m)], [kernel._lin]
        ):
            return None
        return _ImplicitRows(rta)

    def rows(
        self, states: FloatArray, u_c: FloatArray
    ) -> tuple[BoolArray, FloatArray, FloatArray, FloatArray]:
        """For each row: whether the fast path applies, and there its rows G (k × r × m)
        and b (k × r) and their slacks at the clipped action `u_c` as the scalar skip test
        computes them (other rows' values unused)."""
        raise NotImplementedError

    def filter_rows(self, states: FloatArray, u_desired: FloatArray) -> FilteredRows:
        out, _ = self.filter_ordered(states, u_desired, np.ones(states.shape[0], dtype=bool))
        return out

    def presolves(self) -> bool:
        """Whether `presolve` decides any row (the closed forms are on)."""
        return bool(self.asif.projection_shortcut)

    def presolve(self, states: FloatArray, u_desired: FloatArray) -> Presolved:
        """The rows decided without the filter's memory: for each row its action and
        whether the filter intervened (both defined where decided), and whether it is
        decided. A function of the rows and of the settings the filter was built from only
        (`rta.batch.Presolving`), each row the same in any batch."""
        k = states.shape[0]
        if not self.presolves():  # switched off after the vector form was built
            return u_desired.copy(), np.zeros(k, dtype=bool), np.zeros(k, dtype=bool)
        u_c = np.minimum(np.maximum(u_desired, self.low), self.high)
        fast, g, b, slack = self.rows(states, u_c)
        decided = fast & (slack.min(axis=1) >= -_ROW_SLACK)
        u_actual = u_c.copy()
        # The most violated row (the first of equal ones) and the box, in closed form.
        todo = np.flatnonzero(fast & ~decided)
        if todo.size:
            worst = slack[todo].argmin(axis=1)
            u_p, ok = self._project(u_desired[todo], g[todo, worst], b[todo, worst])
            if g.shape[1] > 1:
                others = _sequential_dot(g[todo], u_p[:, None, :], -b[todo])
                ok &= others.min(axis=1) >= -PROJECTION_SLACK
            u_actual[todo[ok]] = u_p[ok]
            decided[todo[ok]] = True
        change = np.sqrt(rows_dot(u_actual - u_desired))
        return u_actual, change > INTERVENTION_TOLERANCE, decided

    def filter_ordered(
        self, states: FloatArray, u_desired: FloatArray, free: BoolArray
    ) -> tuple[FilteredRows, BoolArray]:
        owner = np.zeros(states.shape[0], dtype=np.intp)
        presolved = self.presolve(states, u_desired)
        return filter_left([self], owner, states, u_desired, free, presolved)

    def _project(
        self, u_d: FloatArray, g: FloatArray, b: FloatArray
    ) -> tuple[FloatArray, BoolArray]:
        """`qp.box_halfspace_projection` of each row where it returns before its
        breakpoints: the clipped point when it meets the row, else the plain projection
        onto the row's boundary when that lies in the box (`ok` False elsewhere)."""
        low, high = self.low, self.high
        at0 = np.minimum(np.maximum(u_d + 0.0 * g, low), high)
        phi0 = _sequential_dot(g, at0, 0.0)
        meets = phi0 >= b
        norm2 = g[:, 0] * g[:, 0]
        for j in range(1, g.shape[1]):
            norm2 = norm2 + g[:, j] * g[:, j]
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = (b - _sequential_dot(g, u_d, 0.0)) / norm2
        plain = u_d + lam[:, None] * g
        inside = (norm2 > 0.0) & (lam > 0.0) & ((low <= plain) & (plain <= high)).all(axis=1)
        u = np.where(meets[:, None], at0, plain)
        return u, meets | inside


class _ExplicitRows(ASIFRows):
    """The explicit ASIF's speed-limit row where the cap screen clears the state."""

    def __init__(self, rta: ExplicitASIF) -> None:
        super().__init__(rta)
        self.explicit = rta

    def rows(
        self, states: FloatArray, u_c: FloatArray
    ) -> tuple[BoolArray, FloatArray, FloatArray, FloatArray]:
        rta = self.explicit
        screen = rta.cap_screen
        assert rta._speed is not None and rta.a_c is not None and screen is not None
        pos, vel, base, slope, delta, lin, cub = rta._speed
        k, m = states.shape[0], rta.model.action_dim
        x = states
        fast = np.isfinite(x).all(axis=1) & screen.clear_rows(x)
        drift = rows_matvec(rta.a_c, x)
        rr, rd = np.zeros(k), np.zeros(k)
        for i in pos:
            rr = rr + x[:, i] * x[:, i]
            rd = rd + x[:, i] * drift[:, i]
        vv, vd = np.zeros(k), np.zeros(k)
        for i in vel:
            vv = vv + x[:, i] * x[:, i]
            vd = vd + x[:, i] * drift[:, i]
        nr, nv = np.sqrt(rr + delta), np.sqrt(vv + delta)
        h = base + slope * nr - nv
        alpha = lin * h + cub * h * h * h
        if rta.negative_rule is not None:
            neg = h < 0.0
            if neg.any():
                alpha[neg] = np.asarray(rta.negative_rule(h[neg], alpha[neg]))
        with np.errstate(divide="ignore"):
            wr = np.where(nr > 0.0, slope / nr, 0.0)
            wv = np.where(nv > 0.0, -1.0 / nv, 0.0)
        g = np.zeros((k, 1, m))
        for i, j, bij in rta._bc_pos:
            g[:, 0, j] = g[:, 0, j] + wr * x[:, i] * bij
        for i, j, bij in rta._bc_vel:
            g[:, 0, j] = g[:, 0, j] + wv * x[:, i] * bij
        b = (-alpha - wr * rd - wv * vd)[:, None]
        return fast, g, b, _sequential_dot(g, u_c[:, None, :], -b)  # from −b, as the scalar


class _ImplicitRows(ASIFRows):
    """The implicit ASIF's speed-limit rows along the unsaturated backup trajectory where
    the cap screen clears the state (`TrajectoryRowKernel.speed_slacks` and `speed_rows`)."""

    def __init__(self, rta: ImplicitASIF) -> None:
        super().__init__(rta)
        self.implicit = rta
        assert rta.kernel is not None
        self.kernel = rta.kernel

    def rows(
        self, states: FloatArray, u_c: FloatArray
    ) -> tuple[BoolArray, FloatArray, FloatArray, FloatArray]:
        rta, kernel = self.implicit, self.kernel
        screen = rta.cap_screen
        assert screen is not None
        loop = rta.closed_loop
        k, n, points, m = states.shape[0], kernel._n, kernel._k, kernel._m
        x = states
        fast = np.isfinite(x).all(axis=1) & screen.clear_rows(x)
        if loop._u_stacked is not None:
            u_b = rows_matvec(loop._u_stacked, x)
            fast &= (np.abs(u_b - loop._centre) <= loop._half).all(axis=1)
        q = stacked_matvec(rows_matvec(kernel._quad, x).reshape(k, 4 * points, n), x)
        base, slope, delta, a1, a3 = kernel._speed
        rr, vv = q[:, 0::4], q[:, 1::4]
        rd, vd = q[:, 2::4], q[:, 3::4]
        nr = np.sqrt(np.where(0.0 > rr, 0.0, rr) + delta)  # max(rr, 0.0) as Python's max
        nv = np.sqrt(np.where(0.0 > vv, 0.0, vv) + delta)
        h = base + slope * nr - nv
        with np.errstate(divide="ignore"):
            wr = np.where(nr > 0.0, slope / nr, 0.0)
            wv = np.where(nv > 0.0, -1.0 / nv, 0.0)
        b = -(a1 * h + a3 * h * h * h) - (wr * rd + wv * vd)
        lin = row_times_matrix(x, kernel._lin).reshape(k, 2 * points, m)
        g = wr[:, :, None] * lin[:, :points] + wv[:, :, None] * lin[:, points:]
        # The skip test's slacks without G: w_r·(e_r·u) + w_v·(e_v·u) − b.
        lu = stacked_matvec(lin, u_c)
        return fast, g, b, wr * lu[:, :points] + wv * lu[:, points:] - b
