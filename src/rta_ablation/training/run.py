"""One training run: resolve its config, train, evaluate, and write its folder atomically."""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import platform
import shutil
import socket
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import CallbackList
from stable_baselines3.common.logger import configure
from stable_baselines3.common.monitor import Monitor

from rta_ablation.errors import UserError
from rta_ablation.rows import (
    FINAL_EVAL_FILE,
    NOISE_EVAL_FILE,
    PROVENANCE_FILE,
    TRAIN_EVAL_FILE,
    EpisodeRow,
    write_rows,
)
from rta_ablation.training import checkpoint
from rta_ablation.training.algorithms import FAST, FastPaths, build_model, load_model
from rta_ablation.training.config import NoiseConfig, RunConfig, run_id
from rta_ablation.training.configurations import learning_components
from rta_ablation.training.evaluation import Evaluator, PeriodicEvaluation, evaluate_under_noise
from rta_ablation.training.factory import check_noise, make_train_env, reward_terms
from rta_ablation.training.parents import start_from_parent
from rta_ablation.training.provenance import Provenance, env_id, git_state, package_versions
from rta_ablation.training.resolve import ResolvedRun, RunSpec, resolve, resolve_run
from rta_ablation.training.run_folder import (
    CONFIG_FILE,
    MODEL_FILE,
    TENSORBOARD_DIR,
    load_run_config,
)
from rta_ablation.training.sb3_hooks import SharedInfoDummyVecEnv, TransitionRewriter
from rta_ablation.training.schema import TrainingConfigError, apply_overrides, dump_yaml, to_dict

logger = logging.getLogger(__name__)


class RunExistsError(UserError, FileExistsError):
    """The run folder already exists; finished runs are never overwritten."""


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


def _resolved(run: RunConfig | ResolvedRun) -> ResolvedRun:
    return run if isinstance(run, ResolvedRun) else resolve(run)


def build_learner(run: RunConfig | ResolvedRun, paths: FastPaths = FAST) -> Learner:
    """Build the model, training env and rewriting callback of a run (nothing is written).

    Args:
        run: the resolved run, or a config, which is resolved here.
        paths: the fast paths to build the model with (`algorithms.FastPaths`).

    Raises:
        TrainingConfigError: bad names in a config.
    """
    resolved = _resolved(run)
    config, configuration = resolved.config, resolved.configuration
    assert config.punished is not None
    torch.set_num_threads(config.torch_threads)
    train_env = make_train_env(config, configuration)
    components = learning_components(reward_terms(train_env), config.punished)
    env = SharedInfoDummyVecEnv([lambda: Monitor(train_env)])
    model = build_model(config, env, configuration, paths)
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


def train(spec: RunSpec, paths: FastPaths = FAST) -> RunResult:
    """Train, evaluate and save the run `spec` into `spec.out_dir / name`.

    Raises:
        TrainingConfigError: bad input (see `resolve_config`), before training starts.
        RunExistsError: the run folder exists already.
    """
    resolved = resolve_run(spec)
    run_dir = Path(spec.out_dir) / (spec.name or resolved.config.run_name)
    return train_config(resolved, run_dir, paths=paths)


def train_config(
    run: RunConfig | ResolvedRun, run_dir: Path, preset_file: str = "", paths: FastPaths = FAST
) -> RunResult:
    """Train one run (resolved, or a config resolved here) into the new folder `run_dir`.

    The folder is built beside `run_dir` under a temporary name and renamed when complete,
    so `run_dir` exists only for finished runs.

    Raises:
        TrainingConfigError: bad names in `config`, before training starts.
        RunExistsError: `run_dir` exists already.
    """
    return train_shared([run], [Path(run_dir)], preset_file=preset_file, paths=paths)[0]


_SHARED_KEYS = ("rta", "rta_profile", "rta_params")


def _check_shareable(runs: Sequence[ResolvedRun]) -> None:
    if len(runs) < 2:
        return
    configs = [r.config for r in runs]
    if runs[0].configuration.rta_in_training:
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
    runs: Sequence[RunConfig | ResolvedRun],
    run_dirs: Sequence[Path],
    preset_file: str = "",
    progress_file: Path | None = None,
    take_over: bool = False,
    paths: FastPaths = FAST,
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
        runs: the runs, resolved or configs resolved here (one is a plain single run).
        run_dirs: their new folders.
        preset_file: the preset YAML the hyperparameters came from (recorded); empty means
            the first run's (see `resolve`).
        progress_file: where to keep the training's progress (steps, budget, wall time) for
            an observer such as the grid runner; None writes none.
        take_over: the caller holds the training's lock (the grid runner): temporary
            folders of earlier attempts are taken over even when their process seems alive.
        paths: the fast paths to build the model with (`algorithms.FastPaths`).

    Raises:
        TrainingConfigError: bad names, or runs that cannot share a training.
        RunExistsError: a run folder exists already.
    """
    prepared = prepare(runs, run_dirs, take_over)
    names = ", ".join(d.name for d in prepared.run_dirs)
    try:
        logger.info("training %s (%d steps)", names, prepared.runs[0].config.total_timesteps)
        session = open_session(prepared, preset_file, progress_file, paths)
        learn(session)
        results = close_session(session)
        commit(prepared)
    except BaseException:
        abandon(prepared)
        raise
    out = [
        dataclasses.replace(r, run_dir=d) for r, d in zip(results, prepared.run_dirs, strict=True)
    ]
    logger.info(
        "finished %s: %.0fs wall, %.0f steps/s",
        names,
        out[0].provenance.wall_time_s,
        out[0].provenance.steps_per_s,
    )
    return out


@dataclass(frozen=True)
class Prepared:
    """A training's runs, resolved and checked, with the temporary folders it writes.

    Attributes:
        runs: the resolved runs (one per folder).
        run_dirs: their final folders.
        tmps: the temporary folders they are built in.
        resume: the checkpoint to resume from, None for a fresh start.
    """

    runs: tuple[ResolvedRun, ...]
    run_dirs: tuple[Path, ...]
    tmps: tuple[Path, ...]
    resume: Path | None


def prepare(
    runs: Sequence[RunConfig | ResolvedRun], run_dirs: Sequence[Path], take_over: bool = False
) -> Prepared:
    """Resolve and check a training's runs and take up its temporary folders (see
    `train_shared`).

    Raises:
        TrainingConfigError: bad names, or runs that cannot share a training.
        RunExistsError: a run folder exists already.
    """
    if len(runs) != len(run_dirs) or not runs:
        raise TrainingConfigError("train_shared needs one run folder per config, at least one")
    resolved = tuple(_resolved(r) for r in runs)
    _check_shareable(resolved)
    dirs = tuple(Path(d) for d in run_dirs)
    for run_dir in dirs:
        if run_dir.exists():
            raise RunExistsError(f"run folder {run_dir} exists already; finished runs are kept")
    tmps, resume = checkpoint.take_up_partials(
        dirs, [run_id(r.config) for r in resolved], take_over
    )
    return Prepared(resolved, dirs, tuple(tmps), resume)


def commit(prepared: Prepared) -> None:
    """Rename a finished training's temporary folders into place (checkpoint removed)."""
    for tmp, run_dir in zip(prepared.tmps, prepared.run_dirs, strict=True):
        if run_dir.exists():
            raise RunExistsError(f"run folder {run_dir} appeared during training; kept it")
        for name in (checkpoint.CHECKPOINT_FILE, checkpoint.OWNER_FILE):
            (tmp / name).unlink(missing_ok=True)
        os.rename(tmp, run_dir)


def abandon(prepared: Prepared) -> None:
    """After a failure or an interruption: temporary folders with a checkpoint stay,
    released by this process, so that the same command resumes from them (once the cause
    of a failure is fixed); those without go."""
    kept = (prepared.tmps[0] / checkpoint.CHECKPOINT_FILE).is_file()
    for tmp in prepared.tmps:
        if kept:
            (tmp / checkpoint.OWNER_FILE).unlink(missing_ok=True)
        else:
            shutil.rmtree(tmp, ignore_errors=True)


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
    runs: Sequence[ResolvedRun],
    tmp: Path,
    sb3_logger: Any,
    progress_file: Path | None,
    paths: FastPaths,
) -> _Training:
    configs = [r.config for r in runs]
    first = configs[0]
    learner = build_learner(runs[0], paths)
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


@dataclass
class Session:
    """A training under way in this process: its runs, folders and live parts.

    Attributes:
        prepared: the runs and their temporary folders.
        preset_file: the preset YAML recorded in the provenance.
        training: the model and callbacks, fresh or taken up from a checkpoint.
        t0: when this process took the training up (`time.perf_counter`).
        setup_s: the seconds `open_session` took (building the model and callbacks, or
            loading the checkpoint).
        group: what the provenance records of a group the training is trained in
            (`training.group`); empty for a training alone.
    """

    prepared: Prepared
    preset_file: str
    training: _Training
    t0: float
    group: dict[str, Any] = dataclasses.field(default_factory=dict)
    setup_s: float = 0.0

    @property
    def configs(self) -> list[RunConfig]:
        return [r.config for r in self.prepared.runs]

    @property
    def callbacks(self) -> list[Any]:
        """The callbacks of every `learn` call, in order (the checkpointer last)."""
        run = self.training
        return [run.rewriter, run.periodic, *([run.checkpointer] if run.checkpointer else [])]

    def learn_budget(self) -> tuple[int, bool]:
        """(`total_timesteps`, `reset_num_timesteps`) of the `learn` call that trains the
        rest of the budget (SB3 adds the steps done to the budget when not resetting)."""
        first = self.configs[0]
        model = self.training.model
        if self.training.resumed:
            return first.total_timesteps - model.num_timesteps, False
        return first.total_timesteps, True


def open_session(
    prepared: Prepared,
    preset_file: str = "",
    progress_file: Path | None = None,
    paths: FastPaths = FAST,
) -> Session:
    """Build the training's model and callbacks, or take them up from its checkpoint."""
    t0 = time.perf_counter()
    # The code and packages this process runs, read before it trains (the provenance
    # records them, not the tree's state when the training ends).
    git_state()
    package_versions()
    runs, tmps = prepared.runs, prepared.tmps
    configs = [r.config for r in runs]
    first = configs[0]
    sb3_logger = configure(str(tmps[0] / TENSORBOARD_DIR), ["tensorboard"])
    resume = prepared.resume
    run = _resumed(configs, tmps[0], sb3_logger, resume) if resume is not None else None
    run = run or _fresh(runs, tmps[0], sb3_logger, progress_file, paths)
    if first.algo == "ppo" and not run.resumed and first.trained_timesteps != first.total_timesteps:
        logger.info(
            "PPO trains whole rollouts of %d steps: %d steps for the budget of %d",
            first.rollout_length,
            first.trained_timesteps,
            first.total_timesteps,
        )
    setup_s = time.perf_counter() - t0
    return Session(prepared, preset_file or runs[0].preset_file, run, t0, setup_s=setup_s)


def learn(session: Session) -> None:
    """Train the rest of the session's budget (nothing when its checkpoint was taken after
    training)."""
    if session.training.phase != checkpoint.TRAINING:
        return
    total, reset = session.learn_budget()
    session.training.model.learn(
        total, callback=CallbackList(session.callbacks), reset_num_timesteps=reset
    )


def close_session(
    session: Session,
    train_s: float | None = None,
    final: list[list[EpisodeRow]] | None = None,
) -> list[RunResult]:
    """Evaluate the trained model and fill the temporary run folders.

    Args:
        session: a session whose training has ended.
        train_s: the training's wall time without evaluations in this process, when it is
            not the session's time so far less its periodic evaluations (a group's members
            record the group's, `training.group`).
        final: the final evaluation's rows per run, when they were played already (a
            group's, together: `evaluation.evaluate_together`); None plays them here.
    """
    run, configs, tmps = session.training, session.configs, session.prepared.tmps
    first = configs[0]
    model, periodic, saver = run.model, run.periodic, run.checkpointer
    if train_s is None:
        train_s = time.perf_counter() - session.t0 - periodic.seconds
    train_s += run.wall_before
    e = first.evaluation
    evaluator = periodic.evaluator
    if final is None:
        final = evaluator.evaluate(model, "final", model.num_timesteps, e.final_episodes)
    noisy, noise_s = evaluate_under_noise(configs, model, e.noise, e.final_episodes)
    model.logger.close()
    wall = run.wall_before + time.perf_counter() - session.t0
    provenance = Provenance(
        versions=package_versions(),
        **git_state(),
        host=socket.gethostname(),
        platform=platform.platform(),
        python=sys.version.split()[0],
        started=run.started,
        finished=datetime.now(timezone.utc).isoformat(),
        wall_time_s=wall,
        train_time_s=train_s,
        eval_time_s=periodic.seconds + noise_s,
        timesteps=model.num_timesteps,
        steps_per_s=model.num_timesteps / max(train_s, 1e-9),
        torch_threads=first.torch_threads,
        preset_file=session.preset_file,
        learning_components=run.rewriter.components,
        env_id=env_id(model.get_env().envs[0]),  # type: ignore[union-attr]
        setup_time_s=session.setup_s,
        checkpoints=saver.summary() if saver is not None else {"checkpoint_every": 0},
        group=dict(session.group),
    )
    tb_dir = tmps[0] / TENSORBOARD_DIR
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
    config = resolve(load_run_config(run_dir)).config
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
