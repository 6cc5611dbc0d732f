"""Experiments: the evaluation-row schema, grid, runner and results store."""

from rta_ablation.experiment.rows import EPISODE_COLUMNS, EpisodeRow

__all__ = ["EPISODE_COLUMNS", "EpisodeRow"]
