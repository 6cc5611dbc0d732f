"""Experiments: grid, runner and results store; re-exports the evaluation-row schema."""

from rta_ablation.rows import EPISODE_COLUMNS, EpisodeRow

__all__ = ["EPISODE_COLUMNS", "EpisodeRow"]
