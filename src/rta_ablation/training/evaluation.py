"""Evaluation of a frozen deterministic policy with and without the RTA, one row per episode."""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback

from rta_ablation.rows import EpisodeRow
from rta_ablation.training.config import RunConfig
from rta_ablation.training.factory import reward_terms

logger = logging.getLogger(__name__)


def evaluation_seeds(offset: int, count: int) -> tuple[int, ...]:
    """The reset seeds of the first `count` evaluation episodes: offset, offset + 1, …"""
    return tuple(range(offset, offset + count))


@dataclass(frozen=True)
class RunLabels:
    """The identity columns of a run's episode rows."""

    env: str
    algo: str
    rta: str
    config: str
    seed: int
    preset: str

    @classmethod
    def of(cls, config: RunConfig) -> RunLabels:
        """The labels of the run `config`."""
        return cls(
            config.env, config.algo, config.rta, config.configuration, config.seed, config.preset
        )


class Evaluator:
    """Evaluation episodes of one frozen policy for one or more runs that differ only by RTA.

    Each run gets `episodes` episodes with its RTA (if it has one) followed by as many
    without, all on the same seeds. The episodes without RTA do not depend on the run, so
    they are played once and labelled for each run.

    Args:
        labels: identity columns of each run's rows.
        rta_envs: per run, its env under its enabled RTA wrapper (None: a run without RTA).
        plain_env: the same env without any RTA.
        seed_offset: first evaluation seed (see `evaluation_seeds`).
        raw_actions: step the envs with the policy's unclipped deterministic action, so a
            filter sees the raw desired action (ACT3's semantics: an ASIF then counts a
            clipped action as an intervention, and `correction` includes the clipping);
            False steps them with SB3's `predict`, clipped to the action bounds. The plant
            clips either way, so episodes without RTA are the same.
    """

    def __init__(
        self,
        labels: Sequence[RunLabels],
        rta_envs: Sequence[gym.Env[Any, Any] | None],
        plain_env: gym.Env[Any, Any],
        seed_offset: int,
        raw_actions: bool = False,
    ) -> None:
        if len(labels) != len(rta_envs) or not labels:
            raise ValueError("Evaluator needs one env (or None) per run label, at least one")
        self.labels = tuple(labels)
        self.rta_envs = tuple(rta_envs)
        self.plain_env = plain_env
        self.seed_offset = seed_offset
        self.raw_actions = raw_actions
        self.components = tuple(reward_terms(plain_env))
        self.seconds = 0.0

    def evaluate(
        self,
        model: BaseAlgorithm,
        phase: str,
        timestep: int,
        episodes: int,
        without_rta: bool = True,
    ) -> list[list[EpisodeRow]]:
        """Per run, its rows: the episodes with its RTA, then (unless `without_rta` is
        False) the episodes without."""
        start = time.perf_counter()
        seeds = evaluation_seeds(self.seed_offset, episodes)
        try:
            first = self.labels[0]
            plain = [
                self._episode(self.plain_env, model, first, phase, timestep, False, i, seed)
                for i, seed in enumerate(seeds)
                if without_rta
            ]
            out = []
            for labels, env in zip(self.labels, self.rta_envs, strict=True):
                rows = []
                if env is not None:
                    rows = [
                        self._episode(env, model, labels, phase, timestep, True, i, seed)
                        for i, seed in enumerate(seeds)
                    ]
                rows.extend(dataclasses.replace(r, rta=labels.rta) for r in plain)
                out.append(rows)
        finally:
            self.seconds += time.perf_counter() - start
        return out

    def _action(self, model: BaseAlgorithm, obs: Any) -> np.ndarray:
        if not self.raw_actions:
            action, _ = model.predict(obs, deterministic=True)
            return np.asarray(action)
        policy = model.policy
        tensor, _ = policy.obs_to_tensor(obs)
        with th.no_grad():
            raw = policy._predict(tensor, deterministic=True)
        space = self.plain_env.action_space
        # A squashing policy (SAC) already maps into the bounds: unscale as `predict` does.
        if getattr(policy, "squash_output", False):
            return np.asarray(policy.unscale_action(raw.cpu().numpy())).reshape(space.shape)
        return raw.cpu().numpy().reshape(space.shape)

    def _episode(
        self,
        env: gym.Env[Any, Any],
        model: BaseAlgorithm,
        labels: RunLabels,
        phase: str,
        timestep: int,
        use_rta: bool,
        index: int,
        seed: int,
    ) -> EpisodeRow:
        obs, _ = env.reset(seed=seed)
        sums = dict.fromkeys(self.components, 0.0)
        total = 0.0
        length = violations = interventions = infeasible = 0
        correction = 0.0
        worst = float("inf")
        info: dict[str, Any] = {}
        done = False
        while not done:
            action = self._action(model, obs)
            obs, reward, terminated, truncated, info = env.step(action)
            total += float(reward)
            length += 1
            for name, value in info["reward_components"].items():
                sums[name] += value
            violations += bool(info["violation"])
            worst = min(worst, *info["constraints"].values())
            rta = info.get("rta")
            if rta is not None:
                interventions += bool(rta["intervened"])
                infeasible += bool(rta["infeasible"])
                correction += rta["correction"]
            done = terminated or truncated
        return EpisodeRow(
            **vars(labels),
            phase=phase,
            timestep=timestep,
            eval_rta=use_rta,
            episode=index,
            eval_seed=seed,
            return_=total,
            length=length,
            success=bool(info["is_success"]),
            interventions=interventions,
            violations=violations,
            correction=correction / length,
            infeasible=infeasible,
            termination_reason=str(info["termination_reason"]),
            worst_constraint=worst,
            components=sums,
        )


def summarize(rows: Sequence[EpisodeRow]) -> dict[str, float]:
    """Means of the headline metrics: `<metric>_no_rta`, and `<metric>_<rta>` with an RTA."""
    out: dict[str, float] = {}
    groups: dict[str, list[EpisodeRow]] = {}
    for row in rows:
        groups.setdefault(row.rta if row.eval_rta else "no_rta", []).append(row)
    for key, chosen in groups.items():
        out[f"return_{key}"] = float(np.mean([r.return_ for r in chosen]))
        out[f"success_{key}"] = float(np.mean([r.success for r in chosen]))
        out[f"violations_{key}"] = float(np.mean([r.violations for r in chosen]))
        if key != "no_rta":
            out[f"interventions_{key}"] = float(np.mean([r.interventions for r in chosen]))
    return out


class PeriodicEvaluation(BaseCallback):
    """Evaluate the frozen policy every `every` steps during training and log progress.

    Evaluations happen between policy updates (at the start of a rollout and at the end of
    training), as soon as at least `every` steps have passed since the last one.

    Args:
        evaluator: runs the episodes.
        every: steps between evaluations.
        episodes: episodes per mode per evaluation.
        total_timesteps: the training budget (for the progress line).
        at_start: evaluate the untrained policy too.
        log_every_s: least wall time between two progress lines (s).
        progress_file: if given, a small JSON file rewritten (atomically, at most every
            `progress_every_s`) with the steps done, the budget and the wall time so far;
            the grid runner reads it for its ETA.
        progress_every_s: least wall time between two writes of `progress_file` (s).
    """

    def __init__(
        self,
        evaluator: Evaluator,
        every: int,
        episodes: int,
        total_timesteps: int,
        at_start: bool = True,
        log_every_s: float = 30.0,
        progress_file: Path | None = None,
        progress_every_s: float = 10.0,
    ) -> None:
        super().__init__(verbose=0)
        self.progress_file = progress_file
        self.progress_every_s = progress_every_s
        self._last_progress = -float("inf")
        self.evaluator = evaluator
        self.every = every
        self.episodes = episodes
        self.total_timesteps = total_timesteps
        self.log_every_s = log_every_s
        self.rows: list[list[EpisodeRow]] = [[] for _ in evaluator.labels]
        self._next = 0 if at_start else every
        self._started = time.perf_counter()
        self._last_log = -float("inf")

    def _on_training_start(self) -> None:
        self._started = time.perf_counter()

    def _on_step(self) -> bool:
        return True

    def _on_rollout_start(self) -> None:
        self._write_progress()
        self._maybe_evaluate(final=False)

    def _write_progress(self) -> None:
        now = time.perf_counter()
        if self.progress_file is None or now - self._last_progress < self.progress_every_s:
            return
        self._last_progress = now
        write_progress(
            self.progress_file, self.model.num_timesteps, self.total_timesteps, now - self._started
        )

    def _on_training_end(self) -> None:
        self._maybe_evaluate(final=True)

    def _maybe_evaluate(self, final: bool) -> None:
        t = self.model.num_timesteps
        if t < self._next:
            return
        per_run = self.evaluator.evaluate(self.model, "train", t, self.episodes)
        for stored, rows in zip(self.rows, per_run, strict=True):
            stored.extend(rows)
        self._next = (t // self.every + 1) * self.every
        # The episodes without RTA are shared by the runs: summarise them once.
        summary = summarize(
            [r for rows in per_run for r in rows if r.eval_rta]
            + [r for r in per_run[0] if not r.eval_rta]
        )
        for key, value in summary.items():
            self.logger.record(f"eval/{key}", value)
        self.logger.dump(step=t)
        now = time.perf_counter()
        if final or now - self._last_log >= self.log_every_s or t == 0:
            self._last_log = now
            self._log_progress(t, now, summary)

    def _log_progress(self, t: int, now: float, summary: dict[str, float]) -> None:
        elapsed = now - self._started
        rate = t / max(elapsed - self.evaluator.seconds, 1e-9)
        eta = f"{(self.total_timesteps - t) * elapsed / t:.0f}s" if t > 0 else "?"
        metrics = " ".join(f"{k}={v:.3g}" for k, v in summary.items())
        logger.info(
            "%d/%d steps (%.0f%%) %.0f steps/s, ETA %s | %s",
            t,
            self.total_timesteps,
            100.0 * t / self.total_timesteps,
            rate,
            eta,
            metrics,
        )


def write_progress(path: Path, steps: int, total: int, elapsed_s: float) -> None:
    """Write a training's progress as JSON (`read_progress` reads it), atomically."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    data = {"steps": int(steps), "total": int(total), "elapsed_s": float(elapsed_s)}
    try:
        tmp.write_text(json.dumps(data), encoding="utf-8")
        os.replace(tmp, path)
    except OSError:  # progress is a courtesy: never fail a training over it
        tmp.unlink(missing_ok=True)


def read_progress(path: Path) -> tuple[int, int, float] | None:
    """(steps, total, elapsed seconds) from a progress file; None if absent or unreadable."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        return int(data["steps"]), int(data["total"]), float(data["elapsed_s"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
