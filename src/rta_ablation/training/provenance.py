"""Where and how a run was produced: the record written to its `provenance.json`."""

from __future__ import annotations

import dataclasses
import functools
import subprocess
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym

VERSIONED_PACKAGES = (
    "rta-ablation",
    "stable-baselines3",
    "gymnasium",
    "torch",
    "numpy",
    "scipy",
    "osqp",
)
"""The packages whose versions can change a run's results."""


@dataclass(frozen=True)
class Provenance:
    """Where and how a run was produced (provenance.json).

    Attributes:
        versions: installed version of each package that can change results.
        git_commit: commit of the source tree when the process's first training started
            (`git_state`), None outside a git checkout.
        git_dirty: the source tree had uncommitted changes to tracked files then.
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
        setup_time_s: wall time this process took to build the training's model, env and
            callbacks (or to load its checkpoint) before its first step (s); part of
            `train_time_s` and `wall_time_s`. The first training of a process includes
            torch's one-time imports (about 1 s for the first `Adam`). 0 in provenance
            written before the field existed.
        checkpoints: `checkpoint_every`, checkpoints written, their wall time (s) and last
            size (bytes), and the steps of the checkpoints the training resumed from.
        group: for a training trained in a group with others in one process
            (`training.group`): its `size`, this training's `index`, whether the gradient
            updates were `stacked`, `agent_steps_per_s`, all members' steps per second of
            the group's training time, and when the group `started` (ISO; it tells the
            group's runs from other groups'). The times above are then the group's: training
            time is the group's without any member's evaluations, and wall time runs from
            when the group built this training's model (within seconds of the group's
            start) to when its folder was written. Empty for a training alone.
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
    setup_time_s: float = 0.0
    checkpoints: dict[str, Any] = dataclasses.field(default_factory=dict)
    group: dict[str, Any] = dataclasses.field(default_factory=dict)


def installed_versions(names: Sequence[str]) -> dict[str, str]:
    """The installed version of each package of `names` ("not installed" when absent)."""
    from importlib import metadata

    out = {}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def package_versions() -> dict[str, str]:
    """Installed versions of the packages that can change results, as this process first
    read them (`open_session` reads them when its first training starts)."""
    return dict(_package_versions())


@functools.cache
def _package_versions() -> dict[str, str]:
    return installed_versions(VERSIONED_PACKAGES)


def git_state() -> dict[str, Any]:
    """`git_commit` and `git_dirty` of the source tree (None outside a git checkout), as this
    process first found them: `open_session` asks when the process's first training starts,
    so a run records the code it ran, not a commit made while it trained."""
    return dict(_git_state())


@functools.cache
def _git_state() -> dict[str, Any]:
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


def env_id(env: gym.Env[Any, Any]) -> str:
    """The versioned Gymnasium id of an env (its class name when unregistered)."""
    spec = env.unwrapped.spec or env.spec
    return spec.id if spec is not None else type(env.unwrapped).__name__
