"""Backup closed loops: trajectories equal stepping the plant under the backup."""

from __future__ import annotations

import numpy as np

from rta_ablation import rta


def test_closed_loop_powers_equal_stepping_the_saturated_backup() -> None:
    f = rta.make("implicit_simplex", "docking3d")
    rng = np.random.default_rng(0)
    for _ in range(200):
        s = np.concatenate([rng.uniform(-150, 150, 3), rng.uniform(-4, 4, 3)])
        traj = f.closed_loop.trajectory(s)
        x = s
        for k in range(1, 6):
            x = f.model.step(x, f.backup(x))
            np.testing.assert_allclose(traj[k], x, rtol=0, atol=1e-9)
