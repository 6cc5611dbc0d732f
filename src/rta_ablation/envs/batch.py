"""Many episodes of one env stepped as arrays: the vector form an env may declare.

An evaluation plays tens of episodes side by side; stepping each one's Gymnasium env in
Python costs far more than the few arithmetic operations of a docking step. An env that
declares a vector form (`BatchableEnv.batch`) steps the states of all of them as arrays.

Every number of a vector step is bitwise what the env's own `step` computes for that row
alone. Elementwise numpy arithmetic is the same IEEE operation per element, so formulas are
written in the scalar code's order. Matrix-vector products are the exception: NumPy hands
`M @ x` to the BLAS, whose kernels sum in an order (and with fused multiply-adds) that
depends on the shape, and a product over a batch of rows (`X @ M.T`) rounds differently from
the products over one row. A stacked product `np.matmul(M, X[:, :, None])` applies the
one-vector kernel to each row; `rows_matvec` uses it, and `exact_rows` checks on random rows
that it does give the per-row results, so a platform where it does not falls back to
stepping the envs one by one.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from rta_ablation.envs.interface import FloatArray

BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]


def rows_matvec(matrix: FloatArray, rows: FloatArray) -> FloatArray:
    """`matrix @ x` for each row x of `rows` (k × n): array (k × p), each row bitwise the
    one-vector product (see the module's docstring; `exact_rows` checks it)."""
    # A strided view would take NumPy's own loop instead of the BLAS kernel: copy it first.
    return np.matmul(matrix, np.ascontiguousarray(rows)[:, :, None])[:, :, 0]


def rows_dot(rows: FloatArray) -> FloatArray:
    """`x @ x` for each row x of `rows` (k × n): the sum of squares left to right, as NumPy's
    one-vector dot of the study's 2- and 3-vectors computes it (`exact_rows` checks it)."""
    total = rows[:, 0] * rows[:, 0]
    for j in range(1, rows.shape[1]):
        total = total + rows[:, j] * rows[:, j]
    return total


def exact_rows(matrices: Sequence[FloatArray], dot_sizes: Sequence[int], scale: float) -> bool:
    """Whether `rows_matvec` of each matrix and `rows_dot` of vectors of each size give
    bitwise the one-vector results on 64 random rows of magnitude about `scale`."""
    rng = np.random.default_rng(0xBA7C4)
    for matrix in matrices:
        rows = rng.normal(size=(64, matrix.shape[1])) * scale
        expected = np.array([matrix @ row for row in rows])
        if not np.array_equal(rows_matvec(matrix, rows), expected):
            return False
    for size in dot_sizes:
        rows = rng.normal(size=(64, size)) * scale
        if not np.array_equal(rows_dot(rows), np.array([float(row @ row) for row in rows])):
            return False
    return True


class BatchStep(NamedTuple):
    """What a vector step returns for its k rows, each what the env's `step` reports.

    Attributes:
        observations: (k × observation) float32.
        rewards: (k,) the returned rewards.
        components: each reward component's (k,) values, in `reward_terms` order.
        constraints: (k × c) the constraint values, in `constraints` order.
        violation: (k,) some constraint is negative.
        terminated, truncated: (k,).
        success: (k,) `info["is_success"]`.
        reasons: the k `info["termination_reason"]` values (None while the episode runs).
    """

    observations: NDArray[np.float32]
    rewards: FloatArray
    components: dict[str, FloatArray]
    constraints: FloatArray
    violation: BoolArray
    terminated: BoolArray
    truncated: BoolArray
    success: BoolArray
    reasons: list[str | None]


class EnvBatch(Protocol):
    """Episodes of one env held as arrays, one slot per episode.

    A slot starts from the state its scalar env instance was just reset to (`start`); from
    then on `step` moves the slots it is given and keeps their episode counters.
    """

    def start(self, slot: int, env: gym.Env[Any, Any]) -> None:
        """Take over the episode `env` (the env's scalar instance, just reset) in `slot`."""
        ...

    def states(self, slots: IntArray) -> FloatArray:
        """The true plant states of `slots` (k × n), as `SafeControlEnv.state` gives them."""
        ...

    def step(self, slots: IntArray, actions: FloatArray) -> BatchStep:
        """Step `slots` with `actions` (k × action), each as the env's `step` would."""
        ...


@runtime_checkable
class BatchableEnv(Protocol):
    """An env that declares a vector form (optional; see docs/interface.md)."""

    def batch(self) -> EnvBatch | None:
        """A vector form with the env's parameters, or None where it has none (e.g. a
        platform whose products `exact_rows` refuses)."""
        ...


def plain_stack(env: gym.Env[Any, Any]) -> bool:
    """Whether only Gymnasium's bookkeeping wrappers (order enforcing, the passive checker)
    sit on the env: no wrapper there changes its observations, rewards or actions, so its
    vector form steps what the stack steps."""
    while isinstance(env, gym.Wrapper):
        if not isinstance(env, (gym.wrappers.OrderEnforcing, gym.wrappers.PassiveEnvChecker)):
            return False
        env = env.env
    return True


def env_batch(env: gym.Env[Any, Any]) -> EnvBatch | None:
    """The vector form of `env` (its bookkeeping wrappers aside), None without one."""
    if not plain_stack(env):
        return None
    base = env.unwrapped
    return base.batch() if isinstance(base, BatchableEnv) else None
