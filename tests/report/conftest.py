"""Shared inputs of the report tests: the hand-made golden rows and small synthetic grids."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from rta_ablation.report import load_rows
from rta_ablation.report.synthetic import SyntheticGrid, synthetic_rows

GOLDEN = Path(__file__).parent / "golden"


@pytest.fixture(scope="session")
def tiny_rows() -> pd.DataFrame:
    """22 final episodes of PPO / 2D docking / explicit simplex, 2 seeds, 2 episodes each.

    `rta_punishment` evaluated without the RTA has seed 1 only (a partial cell). The
    hand-computed cells are spelled out in test_tables.py.
    """
    return load_rows(GOLDEN / "tiny_rows.csv")


SMALL_GRID = SyntheticGrid(
    envs=("docking2d",),
    algos=("ppo",),
    rtas=("explicit_simplex", "implicit_simplex"),
    configs=("baseline", "rta_no_punishment", "rta_punishment"),
    seeds=(11, 12, 13, 14),
    final_episodes=20,
    train_episodes=5,
    timesteps=(0, 1000, 2000, 3000),
)


@pytest.fixture(scope="session")
def small_rows() -> pd.DataFrame:
    """A small synthetic grid: 2 RTA approaches × 3 configurations × 4 seeds, with curves."""
    return synthetic_rows(SMALL_GRID, seed=3)
