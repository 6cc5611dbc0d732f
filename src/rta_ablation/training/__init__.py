"""Training runs: configurations, presets, the transition-rewriting layer and evaluation.

The light parts (configs, presets, configurations, resolution, env factories) import at
once; the parts that need torch and stable-baselines3 (models, evaluation, training) load
when first used, so that planning a grid or reading a results folder stays light.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from rta_ablation.training.config import (
    ALGORITHMS,
    EvalConfig,
    NoiseConfig,
    PPOConfig,
    Preset,
    RunConfig,
    SACConfig,
)
from rta_ablation.training.configurations import (
    CONFIGURATIONS,
    Configuration,
    learning_components,
    resolve_punished,
)
from rta_ablation.training.factory import (
    NO_RTA,
    make_plain_env,
    make_rta_env,
    make_train_env,
    rta_choices,
)
from rta_ablation.training.presets import available_presets, load_preset, presets_dir
from rta_ablation.training.provenance import Provenance
from rta_ablation.training.resolve import (
    ResolvedRun,
    RunSpec,
    resolve,
    resolve_config,
    resolve_run,
)
from rta_ablation.training.run_folder import load_run_config
from rta_ablation.training.schema import TrainingConfigError, apply_overrides, dump_yaml, load_yaml

if TYPE_CHECKING:
    from rta_ablation.training.algorithms import build_model, load_model
    from rta_ablation.training.evaluation import (
        Evaluator,
        PeriodicEvaluation,
        RunLabels,
        evaluate_under_noise,
        evaluation_seeds,
    )
    from rta_ablation.training.run import (
        Learner,
        RunExistsError,
        RunResult,
        build_learner,
        evaluate_run,
        train,
        train_config,
        train_shared,
    )
    from rta_ablation.training.sb3_hooks import TransitionRewriter

_HEAVY: dict[str, str] = {
    "build_model": "algorithms",
    "load_model": "algorithms",
    "Evaluator": "evaluation",
    "PeriodicEvaluation": "evaluation",
    "RunLabels": "evaluation",
    "evaluate_under_noise": "evaluation",
    "evaluation_seeds": "evaluation",
    "Learner": "run",
    "RunExistsError": "run",
    "RunResult": "run",
    "build_learner": "run",
    "evaluate_run": "run",
    "train": "run",
    "train_config": "run",
    "train_shared": "run",
    "TransitionRewriter": "sb3_hooks",
}
"""Names of the modules that import torch and stable-baselines3, by the module holding them."""


def __getattr__(name: str) -> Any:
    module = _HEAVY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


__all__ = [
    "ALGORITHMS",
    "CONFIGURATIONS",
    "NO_RTA",
    "Configuration",
    "EvalConfig",
    "Evaluator",
    "Learner",
    "NoiseConfig",
    "PPOConfig",
    "PeriodicEvaluation",
    "Preset",
    "Provenance",
    "ResolvedRun",
    "RunConfig",
    "RunExistsError",
    "RunLabels",
    "RunResult",
    "RunSpec",
    "SACConfig",
    "TrainingConfigError",
    "TransitionRewriter",
    "apply_overrides",
    "available_presets",
    "build_learner",
    "build_model",
    "dump_yaml",
    "evaluate_run",
    "evaluate_under_noise",
    "evaluation_seeds",
    "learning_components",
    "load_model",
    "load_preset",
    "load_run_config",
    "load_yaml",
    "make_plain_env",
    "make_rta_env",
    "make_train_env",
    "presets_dir",
    "resolve",
    "resolve_config",
    "resolve_punished",
    "resolve_run",
    "rta_choices",
    "train",
    "train_config",
    "train_shared",
]
