"""A finished run's folder: the names of its files and its stored config."""

from __future__ import annotations

from pathlib import Path

from rta_ablation.training.config import RunConfig
from rta_ablation.training.schema import load_yaml
from rta_ablation.user_code import import_modules

CONFIG_FILE = "config.yaml"
"""The run's resolved config, every field written."""
MODEL_FILE = "model.zip"
"""The trained SB3 model."""
TENSORBOARD_DIR = "tensorboard"
"""SB3's and the evaluations' TensorBoard scalars."""


def load_run_config(run_dir: Path) -> RunConfig:
    """The resolved config saved in a run folder, once the modules it lists are imported.

    Raises:
        TrainingConfigError: no readable config.
        UserCodeError: a module of the run's that cannot be imported.
    """
    config: RunConfig = load_yaml(RunConfig, Path(run_dir) / CONFIG_FILE)
    import_modules(config.imports)
    return config
