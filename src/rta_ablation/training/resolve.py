"""Resolution of a run: every name checked and every default filled in, once, before anything
trains; the result (`ResolvedRun`) is what training, evaluation and the grid take.

It needs neither torch nor stable-baselines3, so planning a grid and reading a results
folder stay light.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rta_ablation.envs.interface import InvalidParameterError, MissingInterfaceError, as_safe_env
from rta_ablation.envs.registration import ENV_IDS, make_env
from rta_ablation.envs.variants import variant_overrides
from rta_ablation.rta import RTAConfigError
from rta_ablation.rta import make as make_filter
from rta_ablation.rta.designs import FILTER_NAMES
from rta_ablation.training.config import DEFAULT_PUNISHMENT_SCALE, RunConfig, check_algo
from rta_ablation.training.configurations import (
    Configuration,
    check_algorithm,
    get_configuration,
    resolve_punished,
)
from rta_ablation.training.factory import (
    NO_RTA,
    check_env_name,
    check_estimates,
    check_noise,
    check_rta,
    reward_terms,
)
from rta_ablation.training.parents import check_parent, load_parent
from rta_ablation.training.presets import load_preset
from rta_ablation.training.presets import preset_file as preset_file_of
from rta_ablation.training.schema import TrainingConfigError, apply_overrides, to_dict
from rta_ablation.user_code import import_modules

_IDENTITY_KEYS = ("env", "algo", "rta", "configuration", "seed", "preset", "imports", "init_from")


@dataclass(frozen=True)
class RunSpec:
    """What to train: one (env, algo, RTA, configuration, seed, preset).

    Attributes:
        env: env short name, registered Gymnasium id, or reference `package.module:attr` to
            an env class or factory (called with the run's `env_overrides`).
        algo: "ppo" or "sac".
        rta: filter name (built-in or registered), reference `package.module:attr` to a
            filter factory `factory(env, profile, **params)`, or "none".
        config: configuration name.
        seed: training seed.
        preset: preset name ("sb3", "spinup") or path to a preset YAML file.
        out_dir: folder that receives the run folder.
        name: run folder name; None means `RunConfig.run_name`.
        overrides: dotted-key changes to the resolved config, e.g.
            `{"total_timesteps": 10_000, "ppo.n_steps": 512, "punished": ["unsafe"]}`.
        imports: modules to import first (they can register envs and filters); recorded in
            the run's config, so every later process imports them again.
        init_from: a finished run folder whose trained model the run starts from (see
            `start_from_parent`); None trains a fresh model.
    """

    env: str
    algo: str
    rta: str = "none"
    config: str = "baseline"
    seed: int = 1630
    preset: str = "sb3"
    out_dir: Path = Path("results/runs")
    name: str | None = None
    overrides: Mapping[str, Any] = field(default_factory=dict)
    imports: Sequence[str] = ()
    init_from: str | Path | None = None


@dataclass(frozen=True)
class ResolvedRun:
    """A run resolved once: what training, evaluation and the grid take.

    Attributes:
        config: the complete config (names checked, punished components and every env
            parameter filled in); written as the run's `config.yaml`.
        configuration: its training configuration.
        preset_file: the preset YAML its hyperparameters came from.
    """

    config: RunConfig
    configuration: Configuration
    preset_file: str


def resolve_run(spec: RunSpec) -> ResolvedRun:
    """The resolved run of `spec`.

    Every name is checked here, before anything trains, once `spec.imports` are imported.

    Raises:
        TrainingConfigError: unknown env, algorithm, configuration, RTA, preset or key; a
            configuration that trains with an RTA given none; invalid punished components;
            an env without the RTA interface.
        UserCodeError: a module or reference of the user's that cannot be loaded.
    """
    if spec.init_from is not None and not str(spec.init_from):
        raise TrainingConfigError("init_from: give a run folder, or None for a fresh model")
    imports = tuple(spec.imports)
    import_modules(imports)
    env = check_env_name(spec.env)
    check_algo(spec.algo)
    configuration = get_configuration(spec.config)
    identity = [key for key in spec.overrides if key.split(".")[0] in _IDENTITY_KEYS]
    if identity:
        raise TrainingConfigError(
            f"override(s) {identity} change the run's identity or imports; set them as RunSpec "
            "fields (env, algo, rta, config, seed, preset, imports)"
        )
    preset, path = load_preset(spec.preset, spec.algo, env)
    config = RunConfig(
        env=env,
        algo=spec.algo,
        rta=spec.rta,
        configuration=configuration.name,
        seed=spec.seed,
        preset=preset.name,
        total_timesteps=preset.total_timesteps,
        evaluation=preset.evaluation,
        ppo=preset.ppo,
        sac=preset.sac,
        imports=imports,
    )
    config = apply_overrides(config, spec.overrides)
    if spec.init_from is not None:
        record, parent = load_parent(Path(spec.init_from))
        config = dataclasses.replace(config, init_from=record)
    resolved = resolve(config, str(path))
    if spec.init_from is not None:
        check_parent(resolved.config, parent)
    return resolved


def resolve_config(spec: RunSpec) -> tuple[RunConfig, Path]:
    """The complete config of `spec` and the preset file it came from (`resolve_run`'s
    config, for callers that want the config alone).

    Raises:
        TrainingConfigError, UserCodeError: as `resolve_run`.
    """
    resolved = resolve_run(spec)
    return resolved.config, Path(resolved.preset_file)


_CHECKED_FILTERS: dict[str, Any] = {}
"""Filters `resolve` built to check a run's filter, by env, env parameters, filter, profile
and filter parameters: a grid resolves hundreds of runs that share a few filters, and a
docking filter's design (an LQR backup, a Riccati solve) is the costly part of the check."""


def resolve(config: RunConfig, preset_file: str = "") -> ResolvedRun:
    """Resolve `config`: import its modules, check its names, fill in its punished
    components and its env parameters (task variant, then `env_overrides`, then the env's
    defaults), and look up its configuration.

    Resolving a resolved run's config again gives the same config.

    Args:
        config: the run's config.
        preset_file: the preset YAML its hyperparameters came from (recorded); empty means
            the presets folder's file of its `preset`.

    Raises:
        TrainingConfigError: unknown names, bad values or an env or filter that does not fit.
        UserCodeError: a module or reference of the user's that cannot be loaded.
    """
    import_modules(config.imports)
    config = dataclasses.replace(config, env=check_env_name(config.env))
    check_algo(config.algo)
    configuration = get_configuration(config.configuration)
    check_algorithm(configuration, config.algo)
    check_rta(config, configuration)
    try:
        env_overrides = {
            **variant_overrides(config.task_variant, config.env),
            **config.env_overrides,
        }
        env = make_env(config.env, **env_overrides)
        as_safe_env(env)
    except (InvalidParameterError, MissingInterfaceError) as exc:
        raise TrainingConfigError(f"env {config.env!r}: {exc}") from None
    if config.rta == NO_RTA:
        if config.rta_params:
            raise TrainingConfigError(
                f"rta_params {sorted(config.rta_params)} given for a run without RTA"
            )
    else:
        key = json.dumps(
            [config.env, env_overrides, config.rta, config.rta_profile, config.rta_params],
            sort_keys=True,
            default=repr,
        )
        # Only the package's own filters on its own envs: a user's name may be registered
        # again with another factory.
        cacheable = config.rta in FILTER_NAMES and config.env in ENV_IDS
        rta = _CHECKED_FILTERS.get(key) if cacheable else None
        if rta is None:
            try:
                rta = make_filter(config.rta, env, profile=config.rta_profile, **config.rta_params)
            except (RTAConfigError, ValueError) as exc:
                raise TrainingConfigError(
                    f"rta {config.rta!r} on env {config.env!r}: {exc}"
                ) from None
            if cacheable:
                _CHECKED_FILTERS[key] = rta
        if configuration.estimated_transitions:
            check_estimates(configuration.name, config.rta, env, rta)
    terms = reward_terms(env)
    punished = resolve_punished(configuration, terms, config.punished)
    if config.punishment_scale != DEFAULT_PUNISHMENT_SCALE and not configuration.punishes:
        raise TrainingConfigError(
            f"punishment_scale {config.punishment_scale!r} given for configuration "
            f"{configuration.name!r}, which punishes nothing; use baseline_punishment or "
            "rta_punishment, or leave punishment_scale at 1"
        )
    # Every env parameter, defaults included, so a saved config rebuilds exactly its env.
    params = getattr(env.unwrapped, "params", None)
    if dataclasses.is_dataclass(params) and not isinstance(params, type):
        env_overrides = to_dict(params)
    config = dataclasses.replace(config, punished=punished, env_overrides=env_overrides)
    check_noise(config, config.evaluation.noise, "evaluation.noise")
    if not preset_file:
        preset_file = str(preset_file_of(config.algo, config.env, config.preset))
    return ResolvedRun(config, configuration, preset_file)


def variant_env_params(env: str, variant: str) -> dict[str, Any]:
    """Every env parameter of `env` under the task variant `variant` (none for an env
    without a parameter dataclass `params`)."""
    params = getattr(make_env(env, **variant_overrides(variant, env)).unwrapped, "params", None)
    return dict(to_dict(params)) if params is not None else {}
