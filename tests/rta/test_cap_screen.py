"""The velocity-cap screen: it drops only rows no action can violate, and changes no decision."""

from __future__ import annotations

import numpy as np
import pytest

from rta_ablation import rta

from .conftest import ASIFS, near_boundary_states


@pytest.mark.parametrize("name", ASIFS)
@pytest.mark.parametrize("env_name", ["docking2d", "docking3d"])
def test_cap_screen_only_drops_rows_no_action_in_the_box_can_violate(
    env_name: str, name: str
) -> None:
    f = rta.make(name, env_name)
    screen = f.cap_screen
    assert screen is not None and 5.0 < screen.velocity_bound < 10.0
    dim = 2 if env_name == "docking2d" else 3
    rng = np.random.default_rng(3)
    n_caps = dim
    cleared = refused = 0
    for _ in range(400):
        # Near the certified corner (largest velocities, positions up to 10 km) and, for
        # the implicit design whose backup saturates above ~2.4 m/s, slower states.
        nu = screen.velocity_bound * rng.choice([rng.uniform(0.8, 1.05), rng.uniform(0.0, 0.25)])
        v = nu * rng.choice([-1.0, 1.0], dim) * rng.uniform(0.9, 1.0, dim)
        s = np.concatenate([rng.uniform(-1, 1, dim) * rng.choice([200.0, 1e4]), v])
        if not screen.clear(s.tolist()):
            refused += 1
            continue
        if name == "implicit_asif" and not f.closed_loop.unsaturated(s):
            continue
        cleared += 1
        g, b, names = f.rows(s, np.zeros(dim))
        caps = [i for i, n in enumerate(names) if n.startswith("velocity_cap")]
        assert len(caps) == n_caps * (1 if name == "explicit_asif" else f.closed_loop.steps + 1)
        # The worst action of the box for a row g·u ≥ b is −sign(g): even it satisfies it.
        worst = -np.abs(g[caps]).sum(axis=1) - b[caps]
        assert worst.min() >= 0.0
    assert cleared >= 50 and refused >= 10


@pytest.mark.parametrize("name", ASIFS)
@pytest.mark.parametrize("env_name", ["docking2d", "docking3d"])
def test_screened_filter_equals_the_unscreened_one(env_name: str, name: str) -> None:
    fast, plain = rta.make(name, env_name), rta.make(name, env_name)
    plain.cap_screen = None
    dim = 2 if env_name == "docking2d" else 3
    rng = np.random.default_rng(8)
    for s in near_boundary_states(dim, rng, 150):
        u_d = rng.uniform(-1.5, 1.5, dim)
        a, b = fast.filter(s, u_d), plain.filter(s, u_d)
        np.testing.assert_allclose(a.u_actual, b.u_actual, atol=1e-7)
        assert (a.intervened, a.active_constraints, a.infeasible) == (
            b.intervened,
            b.active_constraints,
            b.infeasible,
        )
