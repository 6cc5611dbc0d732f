"""The docking stop-LQR and the pendulum backup controller."""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg

from rta_ablation import rta
from rta_ablation.envs import cwh_continuous
from rta_ablation.rta import AngleFeedback, StopLQR

from .conftest import MASS, N


def test_stop_lqr_gain_matches_the_riccati_solution_and_reference_values() -> None:
    a_c, b_c = cwh_continuous(2, N, MASS)
    lqr = StopLQR(a_c, b_c, (2, 3), -np.ones(2), np.ones(2))
    p = scipy.linalg.solve_continuous_are(a_c, b_c, 0.05 * np.eye(4), 1000.0 * np.eye(2))
    np.testing.assert_allclose(lqr.gain, b_c.T @ p / 1000.0, rtol=1e-12)
    # Values of the reference design (velocity block of K in 2D).
    np.testing.assert_allclose(lqr.k_v, [[0.412751, 3.31e-5], [3.31e-5, 0.411647]], atol=2e-6)


def test_stop_lqr_acts_on_velocity_only_and_saturates() -> None:
    a_c, b_c = cwh_continuous(3, N, MASS)
    lqr = StopLQR(a_c, b_c, (3, 4, 5), -np.ones(3), np.ones(3))
    at_rest = np.array([120.0, -40.0, 10.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(lqr(at_rest), np.zeros(3))
    slow = np.array([5.0, 5.0, 5.0, 0.2, -0.1, 0.05])
    np.testing.assert_allclose(lqr(slow), -lqr.k_v @ slow[3:])
    fast = np.array([0.0, 0.0, 0.0, 9.0, -9.0, 0.0])
    np.testing.assert_array_equal(lqr(fast), [-1.0, 1.0, 0.0])


def test_pendulum_backup_is_the_papers_saturated_feedback() -> None:
    f = rta.make("implicit_simplex", "pendulum")
    assert isinstance(f._backup, AngleFeedback)
    np.testing.assert_allclose(f.backup(np.array([0.5, 3.0])), [-16.0 / math.pi])
    np.testing.assert_array_equal(f.backup(np.array([-2.0, 0.0])), [15.0])
