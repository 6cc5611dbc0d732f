"""The implicit ASIF's row kernel: the rows and slacks of the general construction."""

from __future__ import annotations

import numpy as np
import pytest

from rta_ablation import rta


@pytest.mark.parametrize("profile", rta.PROFILES)
@pytest.mark.parametrize("env_name", ["docking2d", "docking3d"])
def test_trajectory_row_kernel_equals_the_general_rows(env_name: str, profile: str) -> None:
    fast = rta.make("implicit_asif", env_name, profile=profile)
    plain = rta.make("implicit_asif", env_name, profile=profile)
    assert fast.kernel is not None
    plain.kernel = None
    rng = np.random.default_rng(12)
    dim = 2 if env_name == "docking2d" else 3
    saturated = 0
    for _ in range(200):
        s = np.concatenate(
            [rng.uniform(-190, 190, dim), rng.uniform(-1, 1, dim) * rng.choice([0.0, 0.5, 5.0])]
        )
        u = rng.uniform(-1, 1, dim)
        saturated += fast.kernel.rows(s) is None
        g1, b1, n1 = fast.rows(s, u)
        g2, b2, n2 = plain.rows(s, u)
        assert n1 == n2
        np.testing.assert_allclose(g1, g2, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(b1, b2, rtol=1e-9, atol=1e-9)
    assert 0 < saturated < 200  # both paths are exercised


@pytest.mark.parametrize("profile", rta.PROFILES)
@pytest.mark.parametrize("env_name", ["docking2d", "docking3d"])
def test_kernel_speed_slacks_equal_the_rows_they_skip(env_name: str, profile: str) -> None:
    f = rta.make("implicit_asif", env_name, profile=profile)
    kernel = f.kernel
    assert kernel is not None
    dim = 2 if env_name == "docking2d" else 3
    rng = np.random.default_rng(14)
    checked = 0
    for _ in range(100):
        s = np.concatenate([rng.uniform(-190, 190, dim), rng.uniform(-1, 1, dim)])
        if not f.closed_loop.unsaturated(s):
            continue
        u = rng.uniform(-1, 1, dim)
        g, b = kernel.rows(s)
        speed = slice(0, f.closed_loop.steps + 1)
        slacks, parts = kernel.speed_slacks(s, u)
        np.testing.assert_allclose(slacks, g[speed] @ u - b[speed], rtol=1e-10, atol=1e-12)
        g_speed, b_speed = kernel.speed_rows(parts)
        np.testing.assert_allclose(g_speed, g[speed], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(b_speed, b[speed], rtol=1e-12, atol=1e-15)
        checked += 1
    assert checked >= 50
