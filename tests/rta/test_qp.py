"""The QPs: exact projections against a dense solver, OSQP set up once, its direct calls."""

from __future__ import annotations

import numpy as np
import osqp
import pytest

from rta_ablation import rta

from .conftest import ASIFS, dense_solution, near_boundary_states


def test_qp_is_set_up_once_and_then_only_updated(monkeypatch: pytest.MonkeyPatch) -> None:
    setups = []
    original = osqp.OSQP.setup

    def counting_setup(self, *args, **kwargs):
        setups.append(1)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(osqp.OSQP, "setup", counting_setup)
    f = rta.make("implicit_asif", "docking2d")
    rng = np.random.default_rng(0)
    for s in near_boundary_states(2, rng, 50):
        f.filter(s, rng.uniform(-1, 1, 2))
    assert len(setups) == 1


@pytest.mark.parametrize("name", ASIFS)
def test_direct_solver_calls_equal_the_wrapper_api(name: str) -> None:
    fast, slow = rta.make(name, "docking3d"), rta.make(name, "docking3d")
    assert fast.qp.direct  # the installed osqp offers the compiled solver's calls
    slow.qp.direct = False
    fast.projection_shortcut = slow.projection_shortcut = False
    rng = np.random.default_rng(11)
    for s in near_boundary_states(3, rng, 40):
        u_d = rng.uniform(-1.5, 1.5, 3)
        a, b = fast.filter(s, u_d), slow.filter(s, u_d)
        np.testing.assert_array_equal(a.u_actual, b.u_actual)
        assert a.solver_status == b.solver_status


def test_box_halfspace_projection_is_the_qp_solution() -> None:
    rng = np.random.default_rng(21)
    kinds = {"interior": 0, "box active": 0, "infeasible": 0}
    for _ in range(300):
        m = int(rng.integers(1, 4))
        u_d = rng.uniform(-2.0, 2.0, m)
        g = rng.normal(size=m) * rng.choice([0.0, 1.0], size=m, p=[0.2, 0.8])
        b = float(rng.uniform(-1.5, 1.5) * max(np.abs(g).sum(), 1e-3))
        low, high = -np.ones(m), np.ones(m)
        got = rta.box_halfspace_projection(u_d.tolist(), g.tolist(), b, low.tolist(), high.tolist())
        reference = dense_solution(u_d, g[None, :], np.array([b]))
        if reference is None:
            assert got is None
            kinds["infeasible"] += 1
            continue
        assert got is not None
        np.testing.assert_allclose(got, reference, atol=1e-7)
        assert float(g @ np.array(got)) >= b - 1e-9
        lifted = np.abs(np.array(got)) >= 1.0 - 1e-12
        kinds[
            "box active" if lifted.any() and float(g @ np.clip(u_d, -1, 1)) < b else "interior"
        ] += 1
    assert min(kinds.values()) >= 10, kinds  # every case is exercised


def test_interval_projection_is_the_closest_feasible_scalar() -> None:
    rng = np.random.default_rng(5)
    grid = np.linspace(-15.0, 15.0, 30001)
    for _ in range(200):
        g, b = rng.normal(size=3).tolist(), rng.normal(size=3).tolist()
        ud = float(rng.uniform(-20.0, 20.0))
        u = rta.interval_projection(ud, g, b, -15.0, 15.0)
        ok = np.all(np.outer(grid, g) >= np.array(b) - 1e-12, axis=1)
        if u is None:
            assert not ok.any()
        else:
            assert ok.any() and all(gj * u >= bj - 1e-12 for gj, bj in zip(g, b, strict=True))
            assert abs(u - ud) <= np.abs(grid[ok] - ud).min() + 1e-9
