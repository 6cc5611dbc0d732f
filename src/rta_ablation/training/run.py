"""One training run: resolve its config, train, evaluate, and write its folder atomically."""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import logging
import os
import platform
import shutil
import socket
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import CallbackList
from stable_baselines3.common.logger import configure
from stable_baselines3.common.monitor import Monitor

from rta_ablation.envs.interface import InvalidParameterError, MissingInterfaceError, as_safe_env
from rta_ablation.envs.registration import ENV_IDS, make_env
from rta_ablation.envs.variants import variant_overrides
from rta_ablation.errors import UserError
from rta_ablation.rows import (
    ACTIONS_COLUMN,
    DETERMINISTIC_ACTIONS,
    EPISODE_COLUMNS,
    FACTOR_PREFIX,
    FINAL_EVAL_FILE,
    NOISE_COLUMNS,
    NOISE_EVAL_FILE,
    NOMINAL_VALUES,
    PROVENANCE_FILE,
    TRAIN_EVAL_FILE,
    EpisodeRow,
)
from rta_ablation.rta import RTAConfigError
from rta_ablation.rta import make as make_filter
from rta_ablation.rta.designs import FILTER_NAMES
from rta_ablation.training import checkpoint
from rta_ablation.training.algorithms import build_model, check_algo, load_model
from rta_ablation.training.config import (
    DEFAULT_PUNISHMENT_SCALE,
    InitFrom,
    NoiseConfig,
    RunConfig,
    TrainingConfigError,
    apply_overrides,
    dump_yaml,
    load_yaml,
    run_id,
    to_dict,
)
from rta_ablation.training.configurations import (
    check_algorithm,
    get_configuration,
    learning_components,
    resolve_punished,
)
from rta_ablation.training.evaluation import Evaluator, PeriodicEvaluation, evaluate_under_noise
from rta_ablation.training.factory import (
    NO_RTA,
    check_env_name,
    check_estimates,
    check_noise,
    check_rta,
    make_train_env,
    reward_terms,
)
from rta_ablation.training.presets import load_preset
from rta_ablation.training.presets import preset_file as preset_path
from rta_ablation.training.sb3_hooks import SharedInfoDummyVecEnv, TransitionRewriter
from rta_ablation.user_code import import_modules

logger = logging.getLogger(__name__)

CONFIG_FILE = "config.yaml"
MODEL_FILE = "model.zip"
TENSORBOARD_DIR = "tensorboard"

_IDENTITY_KEYS = ("env", "algo", "rta", "configuration", "seed", "preset", "imports", "init_from")
_VERSIONED_PACKAGES = (
    "rta-ablation",
    "stable-baselines3",
    "gymnasium",
    "torch",
    "numpy",
    "scipy",
    "osqp",
)


class RunExistsError(UserError, FileExistsError):
    """The run folder already exists; finished runs are never overwritten."""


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
class Provenance:
    """Where and how a run was produced (provenance.json).

    Attributes:
        versions: installed version of each package that can change results.
        git_commit: commit of the source tree, None outside a git checkout.
        git_dirty: the source tree had uncommitted changes to tracked files.
        host: host name.
        platform: OS and machine.
        python: Python version.
        started: start time (UTC, ISO 8601).
        finished: end time (UTC, ISO 8601).
        wall_time_s: total wall time (s).
        train_time_s: wall time of training without the evaluations in it (s).
        eval_time_s: wall time of all evaluations (s).
        timesteps: environment steps trained.
        steps_per_s: `timesteps / train_time_s`.
        torch_threads: torch intra-op threads.
        preset_file: the preset YAML the hyperparameters came from.
        learning_components: reward components summed into the learning reward.
        env_id: the versioned Gymnasium id of the run's env.
        checkpoints: `checkpoint_every`, checkpoints written, their wall time (s) and last
            size (bytes), and the steps of the checkpoints the training resumed from.
    """

    versions: dict[str, str]
    git_commit: str | None
    git_dirty: bool | None
    host: str
    platform: str
    python: str
    started: str
    finished: str
    wall_time_s: float
    train_time_s: float
    eval_time_s: float
    timesteps: int
    steps_per_s: float
    torch_threads: int
    preset_file: str
    learning_components: tuple[str, ...]
    env_id: str = ""
    checkpoints: dict[str, Any] = dataclasses.field(default_factory=dict)


@dataclass(frozen=True)
class RunResult:
    """A finished run.

    Attributes:
        run_dir: its folder.
        config: its resolved config.
        train_rows: evaluation episodes during training.
        final_rows: evaluation episodes after training.
        provenance: how it was produced.
    """

    run_dir: Path
    config: RunConfig
    train_rows: tuple[EpisodeRow, ...]
    final_rows: tuple[EpisodeRow, ...]
    provenance: Provenance


def resolve_config(spec: RunSpec) -> tuple[RunConfig, Path]:
    """The complete config of `spec` and the preset file it came from.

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
    config = _complete(apply_overrides(config, spec.overrides))
    if spec.init_from is not None:
        record, parent = load_parent(Path(spec.init_from))
        config = dataclasses.replace(config, init_from=record)
        check_parent(config, parent)
    return config, path


PARENT_FILES = (CONFIG_FILE, MODEL_FILE, FINAL_EVAL_FILE, PROVENANCE_FILE)
"""Files of a finished run folder that a run can start from."""


def load_parent(folder: Path) -> tuple[InitFrom, RunConfig]:
    """The record (`InitFrom`) and the config of the finished run in `folder`.

    Raises:
        TrainingConfigError: no such folder, or a run that has not finished.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise TrainingConfigError(f"init_from: no run folder {folder}")
    missing = [name for name in PARENT_FILES if not (folder / name).is_file()]
    if missing:
        raise TrainingConfigError(
            f"init_from: {folder} is not a finished run (no {', '.join(missing)}); train it "
            "first, or start from another run"
        )
    parent = load_run_config(folder)
    return InitFrom(folder=str(folder.resolve()), run_id=run_id(parent)), parent


def _architecture(config: RunConfig) -> dict[str, Any]:
    """The settings that shape a run's networks (what a parent and its child share)."""
    if config.ppo is not None:
        p = config.ppo
        return {
            "ppo.net_arch_pi": p.net_arch_pi,
            "ppo.net_arch_vf": p.net_arch_vf,
            "ppo.activation": p.activation,
        }
    assert config.sac is not None
    return {"sac.net_arch": config.sac.net_arch, "sac.activation": config.sac.activation}


def _spaces(config: RunConfig) -> tuple[gym.Space[Any], gym.Space[Any]]:
    import_modules(config.imports)
    env = make_env(config.env, **config.env_overrides)
    return env.observation_space, env.action_space


def check_parent(child: RunConfig, parent: RunConfig) -> None:
    """Check that `child` can start from the model of `parent` (its `init_from`).

    Raises:
        TrainingConfigError: another algorithm, env, observation or action space, or
            network shape.
    """
    assert child.init_from is not None
    where = f"init_from {child.init_from.folder}"
    for key in ("algo", "env"):
        mine, theirs = getattr(child, key), getattr(parent, key)
        if mine != theirs:
            raise TrainingConfigError(
                f"{where}: the parent's {key} is {theirs!r}, this run's {mine!r}; a run starts "
                f"only from a model of its own {key}"
            )
    ours, theirs = _architecture(child), _architecture(parent)
    changed = [f"{k} {theirs[k]!r} -> {ours[k]!r}" for k in ours if ours[k] != theirs[k]]
    if changed:
        raise TrainingConfigError(
            f"{where}: the networks differ from the parent's ({'; '.join(changed)}); keep the "
            "parent's architecture"
        )
    for name, mine, theirs in zip(
        ("observation", "action"), _spaces(child), _spaces(parent), strict=True
    ):
        if mine != theirs:
            raise TrainingConfigError(
                f"{where}: the parent's {name} space is {theirs}, this run's {mine} (their env "
                "parameters or task variants differ); keep the parent's spaces"
            )


def start_from_parent(model: BaseAlgorithm, config: RunConfig) -> None:
    """Load the trained parameters of `config.init_from` into the new `model`.

    What continues: the parent's policy parameters (PPO: actor, critic and log std; SAC:
    actor, both critics and their targets) and SAC's learnt entropy coefficient when both
    runs learn it. What starts afresh: the optimizers' state (with the child's learning
    rates), the timestep counter (the child trains `total_timesteps` of its own), SAC's
    replay buffer (not saved with a model) and, with it, the child's warm-up
    (`sac.learning_starts`, `sac.start_steps`), and the child's random streams (its seed).

    Raises:
        TrainingConfigError: the parent folder is missing, unfinished, holds another run
            than the one planned, or its model does not fit (see `check_parent`).
    """
    record = config.init_from
    assert record is not None
    found, parent = load_parent(Path(record.folder))
    if found.run_id != record.run_id:
        raise TrainingConfigError(
            f"init_from {record.folder}: holds run {found.run_id}, not the parent "
            f"{record.run_id} this run was planned from"
        )
    check_parent(config, parent)
    trained = load_model(parent, Path(record.folder) / MODEL_FILE)
    model.policy.load_state_dict(trained.policy.state_dict())
    mine, theirs = getattr(model, "log_ent_coef", None), getattr(trained, "log_ent_coef", None)
    if mine is not None and theirs is not None:
        with torch.no_grad():
            mine.copy_(theirs)


def variant_env_params(env: str, variant: str) -> dict[str, Any]:
    """Every env parameter of `env` under the task variant `variant` (none for an env
    without a parameter dataclass `params`)."""
    params = getattr(make_env(env, **variant_overrides(variant, env)).unwrapped, "params", None)
    return dict(to_dict(params)) if params is not None else {}


_CHECKED_FILTERS: dict[str, Any] = {}
"""Filters `_complete` built to check a run's filter, by env, env parameters, filter, profile
and filter parameters: a grid resolves hundreds of runs that share a few filters, and a
docking filter's design (an LQR backup, a Riccati solve) is the costly part of the check."""


def _complete(config: RunConfig) -> RunConfig:
    """Import the modules of `config`, check its names, fill in its punished components and
    resolve its env parameters (task variant, then `env_overrides`, then the env's
    defaults)."""
    import_modules(config.imports)
    config = dataclasses.replace(config, env=check_env_name(config.env))
    check_algo(config.algo)
    configuration = get_configuration(config.configuration)
    check_algorithm(configuration, config.algo)
    check_rta(config)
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
    return config


@dataclass
class Learner:
    """A run's model wired to its training env and transition-rewriting callback.

    Attributes:
        config: the resolved run config.
        model: the SB3 model (seeded; untrained, or holding its parent's parameters).
        rewriter: the callback that writes the configuration's transitions; pass it to
            every `model.learn` call.
        train_env: the training env (under SB3's Monitor and DummyVecEnv).
        components: the reward components of the learning reward.
    """

    config: RunConfig
    model: BaseAlgorithm
    rewriter: TransitionRewriter
    train_env: gym.Env[Any, Any]
    components: tuple[str, ...]


def build_learner(config: RunConfig) -> Learner:
    """Build the model, training env and rewriting callback of `config` (nothing is written).

    Raises:
        TrainingConfigError: bad names in `config`.
    """
    config = _complete(config)
    assert config.punished is not None
    configuration = get_configuration(config.configuration)
    torch.set_num_threads(config.torch_threads)
    train_env = make_train_env(config)
    components = learning_components(reward_terms(train_env), config.punished)
    model = build_model(config, SharedInfoDummyVecEnv([lambda: Monitor(train_env)]))
    if config.init_from is not None:
        start_from_parent(model, config)
    scales = dict.fromkeys(config.punished, config.punishment_scale)
    rewriter = TransitionRewriter(
        components,
        configuration.corrected_action,
        scales,
        estimated=configuration.estimated_transitions,
    )
    return Learner(config, model, rewriter, train_env, components)


def train(spec: RunSpec) -> RunResult:
    """Train, evaluate and save the run `spec` into `spec.out_dir / name`.

    Raises:
        TrainingConfigError: bad input (see `resolve_config`), before training starts.
        RunExistsError: the run folder exists already.
    """
    config, preset_path = resolve_config(spec)
    run_dir = Path(spec.out_dir) / (spec.name or config.run_name)
    return train_config(config, run_dir, preset_file=str(preset_path))


def train_config(config: RunConfig, run_dir: Path, preset_file: str = "") -> RunResult:
    """Train the fully specified run `config` into the new folder `run_dir`.

    The folder is built beside `run_dir` under a temporary name and renamed when complete,
    so `run_dir` exists only for finished runs.

    Raises:
        TrainingConfigError: bad names in `config`, before training starts.
        RunExistsError: `run_dir` exists already.
    """
    return train_shared([config], [Path(run_dir)], preset_file=preset_file)[0]


_SHARED_KEYS = ("rta", "rta_profile", "rta_params")


def _check_shareable(configs: Sequence[RunConfig]) -> None:
    if len(configs) < 2:
        return
    if get_configuration(configs[0].configuration).rta_in_training:
        raise TrainingConfigError(
            f"configuration {configs[0].configuration!r} trains with the RTA: each RTA needs "
            "its own training"
        )

    def training_view(config: RunConfig) -> dict[str, Any]:
        data = to_dict(config)
        for key in _SHARED_KEYS:
            data.pop(key)
        return dict(data)

    first = training_view(configs[0])
    for config in configs[1:]:
        if training_view(config) != first:
            raise TrainingConfigError(
                "runs sharing a training may differ only in "
                f"{list(_SHARED_KEYS)}: {config.run_name} differs from {configs[0].run_name}"
            )


def train_shared(
    configs: Sequence[RunConfig],
    run_dirs: Sequence[Path],
    preset_file: str = "",
    progress_file: Path | None = None,
    take_over: bool = False,
) -> list[RunResult]:
    """Train once for runs that share their training and write one folder per run.

    Runs share a training when their configuration trains without the RTA and they differ
    only in `rta`, `rta_profile` and `rta_params`: the policy is the same, and each run is evaluated
    (during and after training) with its own RTA. Each folder is complete on its own
    (config, provenance, rows, model, TensorBoard log) and renamed into place at the end.

    An unfinished earlier attempt of the same runs resumes from its checkpoint (see
    `training.checkpoint`) when its temporary folder holds a good one; a bad checkpoint is
    reported in one line and the training starts from step 0.

    Args:
        configs: the runs (one config is a plain single run).
        run_dirs: their new folders.
        preset_file: the preset YAML the hyperparameters came from (recorded); empty means
            the presets folder's file of `preset`.
        progress_file: where to keep the training's progress (steps, budget, wall time) for
            an observer such as the grid runner; None writes none.
        take_over: the caller holds the training's lock (the grid runner): temporary
            folders of earlier attempts are taken over even when their process seems alive.

    Raises:
        TrainingConfigError: bad names, or runs that cannot share a training.
        RunExistsError: a run folder exists already.
    """
    if len(configs) != len(run_dirs) or not configs:
        raise TrainingConfigError("train_shared needs one run folder per config, at least one")
    configs = [_complete(c) for c in configs]
    _check_shareable(configs)
    run_dirs = [Path(d) for d in run_dirs]
    for run_dir in run_dirs:
        if run_dir.exists():
            raise RunExistsError(f"run folder {run_dir} exists already; finished runs are kept")
    first = configs[0]
    if not preset_file:
        preset_file = str(preset_path(first.algo, first.env, first.preset))
    run_ids = [run_id(c) for c in configs]
    tmps, resume = checkpoint.take_up_partials(run_dirs, run_ids, take_over)
    names = ", ".join(d.name for d in run_dirs)
    try:
        logger.info("training %s (%d steps)", names, first.total_timesteps)
        results = _train_into(configs, tmps, preset_file, progress_file, resume)
        for tmp, run_dir in zip(tmps, run_dirs, strict=True):
            if run_dir.exists():
                raise RunExistsError(f"run folder {run_dir} appeared during training; kept it")
            for name in (checkpoint.CHECKPOINT_FILE, checkpoint.OWNER_FILE):
                (tmp / name).unlink(missing_ok=True)
            os.rename(tmp, run_dir)
    except BaseException:
        # Interrupted or failed: a folder with a checkpoint stays, released by this process,
        # so that the same command resumes from it (once the cause of a failure is fixed);
        # one without goes.
        kept = (tmps[0] / checkpoint.CHECKPOINT_FILE).is_file()
        for tmp in tmps:
            if kept:
                (tmp / checkpoint.OWNER_FILE).unlink(missing_ok=True)
            else:
                shutil.rmtree(tmp, ignore_errors=True)
        raise
    out = [dataclasses.replace(r, run_dir=d) for r, d in zip(results, run_dirs, strict=True)]
    logger.info(
        "finished %s: %.0fs wall, %.0f steps/s",
        names,
        out[0].provenance.wall_time_s,
        out[0].provenance.steps_per_s,
    )
    return out


@dataclass
class _Training:
    """A training's live parts, fresh or taken up from a checkpoint."""

    model: BaseAlgorithm
    rewriter: TransitionRewriter
    periodic: PeriodicEvaluation
    checkpointer: checkpoint.Checkpointer | None
    started: str
    phase: str
    wall_before: float
    resumed: bool = False


def _fresh(
    configs: Sequence[RunConfig],
    tmp: Path,
    sb3_logger: Any,
    progress_file: Path | None,
) -> _Training:
    first = configs[0]
    learner = build_learner(first)
    model = learner.model
    model.set_logger(sb3_logger)
    e = first.evaluation
    periodic = PeriodicEvaluation(
        Evaluator.for_runs(configs),
        every=e.every,
        episodes=e.episodes,
        total_timesteps=first.total_timesteps,
        at_start=e.at_start,
        progress_file=progress_file,
        # Their own evaluators: the final evaluation under noise below builds fresh ones,
        # so its rows do not depend on `noise_periodic` (a filter's warm start).
        noisy=[Evaluator.for_runs(configs, noise=s) for s in e.noise] if e.noise_periodic else (),
    )
    started = datetime.now(timezone.utc).isoformat()
    saver = None
    if first.checkpoint_every > 0:
        saver = checkpoint.Checkpointer(
            tmp,
            first.checkpoint_every,
            [run_id(c) for c in configs],
            first.total_timesteps,
            [learner.rewriter, periodic],
            started,
        )
    return _Training(model, learner.rewriter, periodic, saver, started, checkpoint.TRAINING, 0.0)


def _resumed(
    configs: Sequence[RunConfig], tmp: Path, sb3_logger: Any, found: Path
) -> _Training | None:
    """The training of a checkpoint, or None (reported) when it cannot be resumed."""
    try:
        header, state = checkpoint.load(found, [run_id(c) for c in configs], sb3_logger)
    except checkpoint.CheckpointError as exc:
        logger.warning("%s; training from step 0", exc)
        return None
    rewriter, periodic, saver = state.callbacks
    assert isinstance(rewriter, TransitionRewriter)
    assert isinstance(periodic, PeriodicEvaluation)
    assert isinstance(saver, checkpoint.Checkpointer)
    torch.set_num_threads(configs[0].torch_threads)
    state.model.set_logger(sb3_logger)
    checkpoint.set_random_states(state.random_states)
    saver.resumed(tmp, state.wall_s, header.steps, configs[0].checkpoint_every)
    periodic.resume_at(state.wall_s)
    logger.info(
        "resuming from the checkpoint at step %d of %d (%s)", header.steps, header.total, found
    )
    return _Training(
        state.model, rewriter, periodic, saver, state.started, header.phase, state.wall_s, True
    )


def _train_into(
    configs: Sequence[RunConfig],
    tmps: Sequence[Path],
    preset_file: str,
    progress_file: Path | None,
    resume: Path | None,
) -> list[RunResult]:
    """Train (from scratch or from the checkpoint `resume`), evaluate and fill the
    temporary run folders."""
    first = configs[0]
    t0 = time.perf_counter()
    tb_dir = tmps[0] / TENSORBOARD_DIR
    sb3_logger = configure(str(tb_dir), ["tensorboard"])
    run = _resumed(configs, tmps[0], sb3_logger, resume) if resume is not None else None
    run = run or _fresh(configs, tmps[0], sb3_logger, progress_file)
    model, periodic, saver = run.model, run.periodic, run.checkpointer
    if first.algo == "ppo" and not run.resumed and first.trained_timesteps != first.total_timesteps:
        logger.info(
            "PPO trains whole rollouts of %d steps: %d steps for the budget of %d",
            first.rollout_length,
            first.trained_timesteps,
            first.total_timesteps,
        )
    if run.phase == checkpoint.TRAINING:
        callbacks = [run.rewriter, periodic, *([saver] if saver is not None else [])]
        if run.resumed:  # SB3 adds the steps done to the budget
            model.learn(
                first.total_timesteps - model.num_timesteps,
                callback=CallbackList(callbacks),
                reset_num_timesteps=False,
            )
        else:
            model.learn(first.total_timesteps, callback=CallbackList(callbacks))
    train_s = run.wall_before + time.perf_counter() - t0 - periodic.seconds
    e = first.evaluation
    evaluator = periodic.evaluator
    final = evaluator.evaluate(model, "final", model.num_timesteps, e.final_episodes)
    noisy, noise_s = evaluate_under_noise(configs, model, e.noise, e.final_episodes)
    model.logger.close()
    wall_s = run.wall_before + time.perf_counter() - t0
    provenance = Provenance(
        versions=package_versions(),
        **git_state(),
        host=socket.gethostname(),
        platform=platform.platform(),
        python=sys.version.split()[0],
        started=run.started,
        finished=datetime.now(timezone.utc).isoformat(),
        wall_time_s=wall_s,
        train_time_s=train_s,
        eval_time_s=periodic.seconds + noise_s,
        timesteps=model.num_timesteps,
        steps_per_s=model.num_timesteps / max(train_s, 1e-9),
        torch_threads=first.torch_threads,
        preset_file=preset_file,
        learning_components=run.rewriter.components,
        env_id=_env_id(model.get_env().envs[0]),  # type: ignore[union-attr]
        checkpoints=saver.summary() if saver is not None else {"checkpoint_every": 0},
    )
    results = []
    for config, tmp, train_rows, final_rows, noise_train, noise_rows in zip(
        configs, tmps, periodic.rows, final, periodic.noise_rows, noisy, strict=True
    ):
        dump_yaml(config, tmp / CONFIG_FILE, omit=False)  # every default recorded
        model.save(tmp / MODEL_FILE)
        if tmp != tmps[0]:
            shutil.copytree(tb_dir, tmp / TENSORBOARD_DIR)
        write_rows(tmp / TRAIN_EVAL_FILE, train_rows, evaluator.components)
        write_rows(tmp / FINAL_EVAL_FILE, final_rows, evaluator.components)
        if e.noise:
            write_rows(tmp / NOISE_EVAL_FILE, [*noise_train, *noise_rows], evaluator.components)
        (tmp / PROVENANCE_FILE).write_text(
            json.dumps(dataclasses.asdict(provenance), indent=2) + "\n", encoding="utf-8"
        )
        results.append(RunResult(tmp, config, tuple(train_rows), tuple(final_rows), provenance))
    return results


def _env_id(env: gym.Env[Any, Any]) -> str:
    spec = env.unwrapped.spec or env.spec
    return spec.id if spec is not None else type(env.unwrapped).__name__


def load_run_config(run_dir: Path) -> RunConfig:
    """The resolved config saved in a run folder, once the modules it lists are imported.

    Raises:
        TrainingConfigError: no readable config.
        UserCodeError: a module of the run's that cannot be imported.
    """
    config: RunConfig = load_yaml(RunConfig, Path(run_dir) / CONFIG_FILE)
    import_modules(config.imports)
    return config


def evaluate_run(
    run_dir: Path,
    episodes: int | None = None,
    raw_actions: bool = False,
    without_rta: bool = True,
    batched: bool | None = None,
    noise: Sequence[NoiseConfig] = (),
    actions: str | None = None,
) -> list[EpisodeRow]:
    """Re-run the final evaluation of the model saved in `run_dir` (nothing is written).

    Args:
        run_dir: a finished run folder.
        episodes: episodes per mode; None means the run's `evaluation.final_episodes`.
        raw_actions: filters see the policy's unclipped action (see `Evaluator`).
        without_rta: also run the episodes without the RTA.
        batched: play the episodes side by side (see `Evaluator`); None means the run's
            `evaluation.batched`. The rows are the same either way.
        noise: noise settings to evaluate under instead of the nominal evaluation: the
            rows of each setting in turn, on the nominal evaluation's seeds.
        actions: "deterministic" or "sampled" (see `EvalConfig.actions`); None means the
            run's `evaluation.actions`.

    Raises:
        TrainingConfigError: not a finished run folder, or a noise setting that does not
            fit the run's env.
    """
    run_dir = Path(run_dir)
    if not (run_dir / MODEL_FILE).is_file():
        raise TrainingConfigError(f"{run_dir} is not a finished run folder (no {MODEL_FILE})")
    config = _complete(load_run_config(run_dir))
    if batched is not None:
        config = apply_overrides(config, {"evaluation.batched": batched})
    if actions is not None:
        config = apply_overrides(config, {"evaluation.actions": actions})
    torch.set_num_threads(config.torch_threads)
    if noise:
        check_noise(config, noise, "noise")
    model = load_model(config, run_dir / MODEL_FILE)
    count = config.evaluation.final_episodes if episodes is None else episodes
    if noise:
        rows, _ = evaluate_under_noise(
            [config], model, noise, count, raw_actions=raw_actions, without_rta=without_rta
        )
        return rows[0]
    evaluator = Evaluator.for_runs([config], raw_actions=raw_actions)
    return evaluator.evaluate(model, "final", model.num_timesteps, count, without_rta)[0]


def row_columns(
    components: Sequence[str], factors: Sequence[str] | None = None, actions: bool = False
) -> list[str]:
    """CSV columns of an episode table with these reward components; with the noise
    columns and these perturbed parameters' factor columns when `factors` is given, and
    the `actions` column (after the episode columns) when `actions` is true."""
    noise = [] if factors is None else [*NOISE_COLUMNS, *(FACTOR_PREFIX + f for f in factors)]
    mode = [ACTIONS_COLUMN] if actions else []
    return [*EPISODE_COLUMNS, *mode, *noise, *(f"return_{name}" for name in components)]


def rows_to_csv(rows: Sequence[EpisodeRow], components: Sequence[str]) -> str:
    """CSV text of episode rows (floats written exactly, as `repr`).

    Rows evaluated under noise add the noise columns (a nominal row among them gets the
    nominal values, a parameter a setting leaves alone the factor 1). A table with any row
    evaluated with sampled actions gets the `actions` column, for every row."""
    levels = [r.noise for r in rows if r.noise is not None]
    factors = sorted({name for level in levels for name in level.factors}) if levels else None
    nominal = {**NOMINAL_VALUES, **{FACTOR_PREFIX + f: 1.0 for f in factors or ()}}
    actions = any(r.actions != DETERMINISTIC_ACTIONS for r in rows)
    buffer = io.StringIO()
    writer = csv.DictWriter(
        buffer, fieldnames=row_columns(components, factors, actions), lineterminator="\n"
    )
    writer.writeheader()
    for row in rows:
        data = row.to_dict()
        if factors is not None:
            data = {**nominal, **data}
        if actions:
            data[ACTIONS_COLUMN] = row.actions
        writer.writerow(data)
    return buffer.getvalue()


def write_rows(path: Path, rows: Sequence[EpisodeRow], components: Sequence[str]) -> None:
    """Write episode rows as CSV."""
    path.write_text(rows_to_csv(rows, components), encoding="utf-8")


def package_versions() -> dict[str, str]:
    """Installed versions of the packages that can change results."""
    return checkpoint.installed_versions(_VERSIONED_PACKAGES)


def git_state() -> dict[str, Any]:
    """`git_commit` and `git_dirty` of the source tree (None outside a git checkout)."""
    here = str(Path(__file__).resolve().parent)
    try:
        commit = subprocess.run(
            ["git", "-C", here, "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
            timeout=10,
        ).stdout.strip()
        status = subprocess.run(
            ["git", "-C", here, "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            check=True,
            timeout=10,
        ).stdout
    except (OSError, subprocess.SubprocessError):
        return {"git_commit": None, "git_dirty": None}
    return {"git_commit": commit, "git_dirty": bool(status.strip())}
