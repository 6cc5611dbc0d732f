"""Runs that start from a finished run's model (`init_from`): find, check and load the parent."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym

from rta_ablation.envs.registration import make_env
from rta_ablation.rows import FINAL_EVAL_FILE, PROVENANCE_FILE
from rta_ablation.training.config import InitFrom, RunConfig, run_id
from rta_ablation.training.run_folder import CONFIG_FILE, MODEL_FILE, load_run_config
from rta_ablation.training.schema import TrainingConfigError
from rta_ablation.user_code import import_modules

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm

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
    # torch and SB3 load here only: checking a parent (at planning) needs neither.
    import torch

    from rta_ablation.training.algorithms import load_model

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
