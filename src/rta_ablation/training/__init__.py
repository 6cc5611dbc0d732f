"""Training runs: configurations, presets, the transition-rewriting layer and evaluation."""

from rta_ablation.training.algorithms import ALGORITHMS, build_model, load_model
from rta_ablation.training.config import (
    EvalConfig,
    PPOConfig,
    Preset,
    RunConfig,
    SACConfig,
    TrainingConfigError,
    apply_overrides,
    dump_yaml,
    load_yaml,
)
from rta_ablation.training.configurations import (
    CONFIGURATIONS,
    Configuration,
    learning_components,
    resolve_punished,
)
from rta_ablation.training.evaluation import (
    Evaluator,
    PeriodicEvaluation,
    RunLabels,
    evaluation_seeds,
)
from rta_ablation.training.factory import (
    NO_RTA,
    make_plain_env,
    make_rta_env,
    make_train_env,
    rta_choices,
)
from rta_ablation.training.presets import available_presets, load_preset, presets_dir
from rta_ablation.training.run import (
    Learner,
    Provenance,
    RunExistsError,
    RunResult,
    RunSpec,
    build_learner,
    evaluate_run,
    load_run_config,
    resolve_config,
    train,
    train_config,
    train_shared,
)
from rta_ablation.training.sb3_hooks import TransitionRewriter

__all__ = [
    "ALGORITHMS",
    "CONFIGURATIONS",
    "NO_RTA",
    "Configuration",
    "EvalConfig",
    "Evaluator",
    "Learner",
    "PPOConfig",
    "PeriodicEvaluation",
    "Preset",
    "Provenance",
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
    "resolve_config",
    "resolve_punished",
    "rta_choices",
    "train",
    "train_config",
    "train_shared",
]
