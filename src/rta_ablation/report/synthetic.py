"""Synthetic evaluation rows with known distributions, for tests, demos and the docs."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pandas as pd

from rta_ablation.report.names import trained_with_rta
from rta_ablation.report.paper import PAPER_SEEDS
from rta_ablation.rows import EPISODE_COLUMNS

DOCKING_RTAS: tuple[str, ...] = (
    "explicit_simplex",
    "explicit_asif",
    "implicit_simplex",
    "implicit_asif",
)
ALL_CONFIGS: tuple[str, ...] = (
    "baseline",
    "baseline_punishment",
    "rta_no_punishment",
    "rta_punishment",
    "rta_corrected_action",
)

DEFAULT_SUCCESS: dict[str, float] = {
    "baseline": 0.55,
    "baseline_punishment": 0.85,
    "rta_no_punishment": 0.9,
    "rta_punishment": 0.9,
    "rta_corrected_action": 0.1,
}
"""Final success probability with the RTA per configuration (before per-seed noise)."""


@dataclass(frozen=True)
class SyntheticGrid:
    """A grid of synthetic runs and the distributions its episodes are drawn from.

    Every run (env, algo, rta, config, seed) gets a final success probability with the RTA,
    p_on = clip(success[config] + N(0, seed_sd²), 0, 1). Without the RTA it is p_on, except for
    configurations in `dependent`, where it is `dependent_factor` · p_on. The RTA also helps
    agents trained without it: `baseline`-type configurations get p_off = p_on − `rta_help`.
    An episode succeeds with that probability; its return is 2 + N(0, 0.3²) on success and
    −20 + N(0, 5²) otherwise (pendulum: 985 + N(0, 3²) and 5 · length). Training evaluations
    follow p(t) = p_final · (1 − exp(−4 t / T)).

    Attributes:
        envs, algos, rtas, configs, seeds: the axes.
        final_episodes: final-evaluation episodes per seed and evaluation mode.
        train_episodes: episodes per periodic evaluation and mode.
        timesteps: training timesteps at which periodic evaluations ran.
        success: p_on per configuration (see `DEFAULT_SUCCESS`).
        seed_sd: per-seed spread of p_on.
        dependent: configurations whose agents depend on the RTA.
        dependent_factor: p_off / p_on for those.
        rta_help: drop of p for agents trained without the RTA when it is removed.
        preset: value of the `preset` column.
    """

    envs: tuple[str, ...] = ("docking2d",)
    algos: tuple[str, ...] = ("ppo",)
    rtas: tuple[str, ...] = ("explicit_simplex",)
    configs: tuple[str, ...] = ALL_CONFIGS
    seeds: tuple[int, ...] = PAPER_SEEDS
    final_episodes: int = 100
    train_episodes: int = 10
    timesteps: tuple[int, ...] = tuple(range(0, 100_001, 10_000))
    success: Mapping[str, float] = field(default_factory=lambda: dict(DEFAULT_SUCCESS))
    seed_sd: float = 0.05
    dependent: tuple[str, ...] = ("rta_no_punishment",)
    dependent_factor: float = 0.35
    rta_help: float = 0.1
    preset: str = "sb3"


def synthetic_rows(grid: SyntheticGrid | Sequence[SyntheticGrid], seed: int = 0) -> pd.DataFrame:
    """Draw every final and periodic evaluation episode of one or more synthetic grids.

    Args:
        grid: axes and distributions (several grids are drawn one after the other).
        seed: random seed; the same seed gives the same rows.

    Returns:
        Rows with `EPISODE_COLUMNS` plus `return_task`.
    """
    rng = np.random.default_rng(seed)
    grids = [grid] if isinstance(grid, SyntheticGrid) else list(grid)
    blocks = [
        block
        for g in grids
        for env in g.envs
        for algo in g.algos
        for rta in g.rtas
        for config in g.configs
        for run_seed in g.seeds
        for block in _run_blocks(g, rng, env, algo, rta, config, run_seed)
    ]
    columns = {name: np.concatenate([b[name] for b in blocks]) for name in blocks[0]}
    rows = pd.DataFrame(columns)
    return rows[[*EPISODE_COLUMNS, "return_task"]]


def paper_grid(seeds: tuple[int, ...] = PAPER_SEEDS, **overrides: Any) -> list[SyntheticGrid]:
    """The paper's 880-run layout as two synthetic grids (pendulum, then docking).

    Args:
        seeds: training seeds.
        **overrides: other `SyntheticGrid` fields, applied to both grids.
    """
    pendulum = SyntheticGrid(
        envs=("pendulum",),
        algos=("ppo", "sac"),
        rtas=("implicit_simplex",),
        configs=("baseline", "rta_no_punishment", "rta_punishment", "rta_corrected_action"),
        seeds=seeds,
    )
    docking = SyntheticGrid(
        envs=("docking2d", "docking3d"),
        algos=("ppo", "sac"),
        rtas=DOCKING_RTAS,
        configs=ALL_CONFIGS,
        seeds=seeds,
    )
    return [replace(g, **overrides) for g in (pendulum, docking)]


def _run_blocks(
    grid: SyntheticGrid,
    rng: np.random.Generator,
    env: str,
    algo: str,
    rta: str,
    config: str,
    run_seed: int,
) -> list[dict[str, np.ndarray]]:
    """Column arrays of every evaluation of one run, one block per evaluation."""
    p_on = float(np.clip(grid.success[config] + rng.normal(0.0, grid.seed_sd), 0.0, 1.0))
    if config in grid.dependent:
        p_off = grid.dependent_factor * p_on
    elif trained_with_rta(config):
        p_off = p_on
    else:
        p_off = max(p_on - grid.rta_help, 0.0)
    t_max = max(grid.timesteps) if grid.timesteps else 1
    evaluations = [(True, p_on, "final", t_max, grid.final_episodes)]
    evaluations.append((False, p_off, "final", t_max, grid.final_episodes))
    for t in grid.timesteps:
        ramp = 1.0 - float(np.exp(-4.0 * t / t_max))
        evaluations.append((True, p_on * ramp, "train", t, grid.train_episodes))
        evaluations.append((False, p_off * ramp, "train", t, grid.train_episodes))
    blocks = []
    for eval_rta, p, phase, timestep, n in evaluations:
        block = _episodes(rng, env, eval_rta and rta != "none", p, n)
        block.update(
            env=np.full(n, env),
            algo=np.full(n, algo),
            rta=np.full(n, rta),
            config=np.full(n, config),
            seed=np.full(n, run_seed),
            preset=np.full(n, grid.preset),
            phase=np.full(n, phase),
            timestep=np.full(n, timestep),
            eval_rta=np.full(n, eval_rta),
        )
        blocks.append(block)
    return blocks


def _episodes(
    rng: np.random.Generator, env: str, with_rta: bool, p: float, n: int
) -> dict[str, np.ndarray]:
    """Column arrays of `n` episodes succeeding with probability `p`."""
    success = rng.random(n) < p
    if env == "pendulum":
        length = np.where(success, 200, rng.integers(20, 200, n))
        ret = np.where(success, 985.0 + rng.normal(0.0, 3.0, n), 5.0 * length)
        reason = np.where(success, "success", "unsafe")
    else:
        length = np.where(success, rng.integers(400, 1000, n), rng.integers(10, 1000, n))
        ret = np.where(success, 2.0 + rng.normal(0.0, 0.3, n), -20.0 + rng.normal(0.0, 5.0, n))
        reason = np.where(success, "success", "crash")
    zeros = np.zeros(n, dtype=np.int64)
    violations = zeros if with_rta else rng.poisson(50.0 * (1.0 - p), n)
    return {
        "episode": np.arange(n),
        "eval_seed": 1000 + np.arange(n),
        "return": ret,
        "length": length,
        "success": success,
        "interventions": rng.poisson(30.0, n) if with_rta else zeros,
        "violations": violations,
        "correction": np.abs(rng.normal(0.5, 0.1, n)) if with_rta else np.zeros(n),
        "infeasible": zeros,
        "termination_reason": reason,
        "worst_constraint": np.where(violations > 0, -1.0, 1.0) * rng.uniform(1e-6, 0.2, n),
        "return_task": ret,
    }
