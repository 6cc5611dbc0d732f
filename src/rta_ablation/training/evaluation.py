"""Evaluation of a frozen deterministic policy with and without the RTA, one row per episode."""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback

from rta_ablation.experiment.rows import EpisodeRow
from rta_ablation.training.config import RunConfig
from rta_ablation.training.factory import RunEnv, reward_terms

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
    """Run evaluation episodes of a model on one env instance, with and without its RTA.

    Args:
        run_env: the evaluation env (and its RTA wrapper, if the run has one).
        labels: identity columns of the rows.
        seed_offset: first evaluation seed (see `evaluation_seeds`).
    """

    def __init__(self, run_env: RunEnv, labels: RunLabels, seed_offset: int) -> None:
        self.run_env = run_env
        self.labels = labels
        self.seed_offset = seed_offset
        self.components = tuple(reward_terms(run_env.env))
        self.seconds = 0.0

    def evaluate(
        self, model: BaseAlgorithm, phase: str, timestep: int, episodes: int
    ) -> list[EpisodeRow]:
        """`episodes` episodes with the RTA (if any) then as many without, same seeds."""
        start = time.perf_counter()
        seeds = evaluation_seeds(self.seed_offset, episodes)
        modes = (True, False) if self.run_env.rta is not None else (False,)
        rows: list[EpisodeRow] = []
        try:
            for use_rta in modes:
                if self.run_env.rta is not None:
                    self.run_env.rta.enabled = use_rta
                for index, seed in enumerate(seeds):
                    rows.append(self._episode(model, phase, timestep, use_rta, index, seed))
        finally:
            if self.run_env.rta is not None:
                self.run_env.rta.enabled = True
            self.seconds += time.perf_counter() - start
        return rows

    def _episode(
        self,
        model: BaseAlgorithm,
        phase: str,
        timestep: int,
        use_rta: bool,
        index: int,
        seed: int,
    ) -> EpisodeRow:
        env = self.run_env.env
        obs, _ = env.reset(seed=seed)
        sums = dict.fromkeys(self.components, 0.0)
        total = 0.0
        length = violations = interventions = infeasible = 0
        correction = 0.0
        info: dict[str, Any] = {}
        done = False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, info = env.step(action)
            total += float(reward)
            length += 1
            for name, value in info["reward_components"].items():
                sums[name] += value
            violations += bool(info["violation"])
            rta = info.get("rta")
            if rta is not None:
                interventions += bool(rta["intervened"])
                infeasible += bool(rta["infeasible"])
                correction += rta["correction"]
            done = terminated or truncated
        return EpisodeRow(
            **vars(self.labels),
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
            components=sums,
        )


def summarize(rows: Sequence[EpisodeRow]) -> dict[str, float]:
    """Means of the headline metrics, keyed `<metric>_rta` / `<metric>_no_rta`."""
    out: dict[str, float] = {}
    for use_rta, suffix in ((True, "rta"), (False, "no_rta")):
        chosen = [r for r in rows if r.eval_rta is use_rta]
        if not chosen:
            continue
        out[f"return_{suffix}"] = float(np.mean([r.return_ for r in chosen]))
        out[f"success_{suffix}"] = float(np.mean([r.success for r in chosen]))
        out[f"violations_{suffix}"] = float(np.mean([r.violations for r in chosen]))
        if use_rta:
            out["interventions_rta"] = float(np.mean([r.interventions for r in chosen]))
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
    """

    def __init__(
        self,
        evaluator: Evaluator,
        every: int,
        episodes: int,
        total_timesteps: int,
        at_start: bool = True,
        log_every_s: float = 30.0,
    ) -> None:
        super().__init__(verbose=0)
        self.evaluator = evaluator
        self.every = every
        self.episodes = episodes
        self.total_timesteps = total_timesteps
        self.log_every_s = log_every_s
        self.rows: list[EpisodeRow] = []
        self._next = 0 if at_start else every
        self._started = time.perf_counter()
        self._last_log = -float("inf")

    def _on_training_start(self) -> None:
        self._started = time.perf_counter()

    def _on_step(self) -> bool:
        return True

    def _on_rollout_start(self) -> None:
        self._maybe_evaluate(final=False)

    def _on_training_end(self) -> None:
        self._maybe_evaluate(final=True)

    def _maybe_evaluate(self, final: bool) -> None:
        t = self.model.num_timesteps
        if t < self._next:
            return
        rows = self.evaluator.evaluate(self.model, "train", t, self.episodes)
        self.rows.extend(rows)
        self._next = (t // self.every + 1) * self.every
        summary = summarize(rows)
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
