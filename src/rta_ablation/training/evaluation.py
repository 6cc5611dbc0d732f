"""Evaluation of a frozen policy with and without the RTA, one row per episode: its
deterministic actions by default, or actions sampled from it with per-episode noise."""

from __future__ import annotations

import dataclasses
import functools
import logging
import time
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, SupportsFloat

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback

from rta_ablation.rows import DETERMINISTIC_ACTIONS, SAMPLED_ACTIONS, EpisodeRow, NoiseLevel
from rta_ablation.rta import RTAFilter, RTAWrapper, memoryless
from rta_ablation.training.config import BATCHED_FORWARD, PER_ROW_FORWARD, NoiseConfig, RunConfig
from rta_ablation.training.factory import (
    NO_RTA,
    EnvFactory,
    make_plain_env,
    make_rta_env,
    noisy_plant,
    reward_terms,
)
from rta_ablation.training.progress import write_progress
from rta_ablation.training.sb3_hooks import (
    deterministic_actor,
    deterministic_rows,
    gaussian_rows,
    stacked_actions,
    stacked_gaussians,
)

logger = logging.getLogger(__name__)


def evaluation_seeds(offset: int, count: int) -> tuple[int, ...]:
    """The reset seeds of the first `count` evaluation episodes: offset, offset + 1, …"""
    return tuple(range(offset, offset + count))


ACTION_NOISE_STREAM = 0x5A3D1E
"""First word of the seed of an episode's action noise under sampled actions (the second is
its reset seed): a stream of its own, apart from the noise settings' (`envs.noise`)."""


def action_noise(seed: int) -> np.random.Generator:
    """The generator of the standard normal draws that sample the actions of the evaluation
    episode with reset seed `seed`: one draw per action component and step, in step order.
    It depends on the reset seed alone, so the episode plays the same noise with every
    filter and without one, for every training seed, batched or not."""
    return np.random.default_rng([ACTION_NOISE_STREAM, seed])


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


_PLAIN = 0
"""Env source index of the env without RTA; run k's env under its RTA is source k + 1."""


@dataclass(frozen=True)
class _Episode:
    """One evaluation episode to play: which env source, its labels and its reset seed."""

    source: int
    labels: RunLabels
    use_rta: bool
    index: int
    seed: int


class _Tally:
    """The running sums of one episode, added step by step in the order the steps happen."""

    def __init__(self, components: Sequence[str]) -> None:
        self.sums = dict.fromkeys(components, 0.0)
        self.total = self.correction = 0.0
        self.length = self.violations = self.interventions = self.infeasible = 0
        self.worst = float("inf")
        self.info: dict[str, Any] = {}

    def add(self, reward: SupportsFloat, info: dict[str, Any]) -> None:
        """Count one step's reward and info."""
        self.total += float(reward)
        self.length += 1
        for name, value in info["reward_components"].items():
            self.sums[name] += value
        self.violations += bool(info["violation"])
        self.worst = min(self.worst, *info["constraints"].values())
        rta = info.get("rta")
        if rta is not None:
            self.interventions += bool(rta["intervened"])
            self.infeasible += bool(rta["infeasible"])
            self.correction += rta["correction"]
        self.info = info

    def row(
        self,
        episode: _Episode,
        phase: str,
        timestep: int,
        noise: NoiseLevel | None,
        actions: str = DETERMINISTIC_ACTIONS,
    ) -> EpisodeRow:
        """The episode's row, once its last step is counted."""
        fields = {
            "return_": self.total,
            "length": self.length,
            "success": bool(self.info["is_success"]),
            "interventions": self.interventions,
            "violations": self.violations,
            "correction": self.correction / self.length,
            "infeasible": self.infeasible,
            "termination_reason": str(self.info["termination_reason"]),
            "worst_constraint": self.worst,
            "components": self.sums,
        }
        return episode_row(episode, fields, phase, timestep, noise, actions)


def episode_row(
    episode: _Episode,
    fields: dict[str, Any],
    phase: str,
    timestep: int,
    noise: NoiseLevel | None,
    actions: str,
) -> EpisodeRow:
    """The row of a finished `episode` from its tally's `fields` (return, length, success,
    counts, correction, termination reason, worst constraint, component sums)."""
    return EpisodeRow(
        **vars(episode.labels),
        phase=phase,
        timestep=timestep,
        eval_rta=episode.use_rta,
        episode=episode.index,
        eval_seed=episode.seed,
        noise=noise,
        actions=actions,
        **fields,
    )


def _finish_key(squash: bool, clip: bool, low: np.ndarray, high: np.ndarray) -> tuple[Any, ...]:
    """What decides an action post-processing's elementwise function (`finish_key`)."""
    return (squash, clip, low.tobytes(), high.tobytes(), low.dtype)


def _drawn(
    mean: np.ndarray, std: np.ndarray, noise: Sequence[np.random.Generator | None]
) -> np.ndarray:
    """`mean + std * ε` per row, ε from the row's episode generator (float32 arithmetic, as
    SB3's `rsample`)."""
    eps = np.empty_like(mean)
    for i, rng in enumerate(noise):
        assert rng is not None  # every lane's episode has started
        eps[i] = rng.standard_normal(mean.shape[1])
    return mean + std * eps


class _RowActions:
    """The deterministic actions of a batch of observations, each bitwise what the sequential
    evaluation computes for it alone.

    A batched forward pass is not: torch's matrix product over N rows (MKL's sgemm) rounds
    differently from its product over one row (sgemv), in the last bits of every layer, with
    one thread or several. So each row runs through the policy on its own, with the batch-1
    kernels, through SB3's operations without its per-call overhead
    (`sb3_hooks.deterministic_rows`, one matrix-vector product per layer and row; other
    policies go through their `_predict`). The
    post-processing is elementwise IEEE arithmetic, the same per row in a batch: SB3's
    `predict` clips to the action bounds (a squashing policy, SAC: unscales instead), and
    `raw_actions` leaves the action unclipped.

    With `batched` (`evaluation.forward: batched`) all rows run through one forward pass
    instead (SB3's deterministic prediction of a batch), faster and not bitwise the rows'.
    """

    def __init__(self, model: BaseAlgorithm, raw_actions: bool, batched: bool = False) -> None:
        self.policy = policy = model.policy
        self.rows = None if batched else deterministic_rows(policy)
        self.actor = deterministic_actor(policy) if self.rows is None else None
        self.batched = batched
        space = policy.action_space
        assert isinstance(space, gym.spaces.Box)  # every env of the study has Box actions
        self.obs_shape: tuple[int, ...] = policy.observation_space.shape or ()
        self.action_shape = space.shape
        self.low, self.high = space.low, space.high
        self.squash = bool(policy.squash_output)
        self.clip = not raw_actions and not self.squash
        if not raw_actions:
            policy.set_training_mode(False)  # as `predict` does

    def _actor(self, obs: th.Tensor) -> th.Tensor:
        """The deterministic actions of a batch: the lean actor, or SB3's `_predict`."""
        if self.actor is not None:
            return self.actor(obs)
        return self.policy._predict(obs, deterministic=True)

    def __call__(self, observations: Sequence[Any]) -> np.ndarray:
        return self.finish(self.forward(np.stack([np.asarray(obs) for obs in observations])))

    def forward(self, stacked: np.ndarray) -> np.ndarray:
        """The policy's actions before `finish` (k × action) for the observations stacked
        along the first axis."""
        with th.no_grad():
            if self.rows is not None:
                out = self.rows(th.as_tensor(stacked).reshape((len(stacked), -1)).float())
            elif self.batched:
                out = self._actor(th.as_tensor(stacked.reshape((-1, *self.obs_shape))))
            else:
                actor = self._actor
                out = th.cat(
                    [actor(th.as_tensor(obs.reshape((-1, *self.obs_shape)))) for obs in stacked]
                )
        return out.numpy().reshape((-1, *self.action_shape))

    def finish(self, actions: np.ndarray) -> np.ndarray:
        """The post-processing of `forward`'s actions, elementwise: SB3's unscaling or
        clipping (none with `raw_actions`)."""
        if self.squash:
            return np.asarray(self.policy.unscale_action(actions))
        if self.clip:
            return np.clip(actions, self.low, self.high)
        return actions

    def finish_key(self) -> tuple[Any, ...]:
        """Equal for two instances whose `finish` is the same elementwise function."""
        return _finish_key(self.squash, self.clip, self.low, self.high)


class _SampledActions:
    """Actions drawn from the policy's Gaussian, row by row, each with its episode's noise.

    Each row's distribution parameters come from the policy's own modules on that row
    alone (PPO and other `ActorCriticPolicy`s: `get_distribution`; SAC: the actor's
    `get_action_dist_params`, log std clamped as SB3 clamps it), so a row does not depend on
    the batch it is in. The Gaussian draw is `mean + std * ε` with ε from the episode's
    `action_noise` generator (float32 arithmetic, as SB3's `rsample`), never from torch's
    global stream; then SAC squashes with tanh and unscales, and PPO clips to the action
    bounds as `predict` does (`raw_actions`: unclipped).
    """

    def __init__(self, model: BaseAlgorithm, raw_actions: bool, batched: bool = False) -> None:
        from stable_baselines3.common.policies import ActorCriticPolicy
        from stable_baselines3.sac.policies import SACPolicy

        self.policy: Any = model.policy
        policy = self.policy
        space = policy.action_space
        assert isinstance(space, gym.spaces.Box)  # every env of the study has Box actions
        self.obs_shape: tuple[int, ...] = policy.observation_space.shape or ()
        self.action_shape = space.shape
        self.low, self.high = space.low, space.high
        if isinstance(policy, SACPolicy):
            self.squash = True
        elif isinstance(policy, ActorCriticPolicy) and not policy.use_sde:
            self.squash = False
        else:
            raise ValueError(
                "evaluation.actions: sampled needs SB3's Gaussian policies (PPO, SAC, without "
                f"gSDE); got {type(policy).__name__}"
            )
        self.clip = not raw_actions
        self.batched = batched
        # Each row through the batch-1 kernels without SB3's per-call work (bitwise its
        # modules on the row alone), where the policy is a plain MLP.
        self.rows = None if batched else gaussian_rows(policy)
        policy.set_training_mode(False)

    def _parameters(self, obs: Any) -> tuple[np.ndarray, np.ndarray]:
        """Mean and standard deviation of the policy's Gaussian at `obs` (one row, or with
        `batched` a stack of rows in one pass)."""
        rows = -1 if self.batched else 1
        tensor = th.as_tensor(np.asarray(obs).reshape((rows, *self.obs_shape)))
        if self.squash:
            mean, log_std, _ = self.policy.actor.get_action_dist_params(tensor)
            std = log_std.exp()
        else:
            normal = self.policy.get_distribution(tensor).distribution
            mean, std = normal.mean, normal.stddev
        if self.batched:
            return mean.numpy().reshape(tensor.shape[0], -1), std.numpy().reshape(
                tensor.shape[0], -1
            )
        return mean.numpy().reshape(-1), std.numpy().reshape(-1)

    def __call__(
        self, observations: Sequence[Any], noise: Sequence[np.random.Generator | None]
    ) -> np.ndarray:
        if self.rows is not None:
            return self._drawn_rows(observations, noise)
        out = []
        with th.no_grad():
            if self.batched:
                means, stds = self._parameters(np.stack([np.asarray(o) for o in observations]))
                params = list(zip(means, stds, strict=True))
            for i, (obs, rng) in enumerate(zip(observations, noise, strict=True)):
                assert rng is not None  # every lane's episode has started
                mean, std = params[i] if self.batched else self._parameters(obs)
                eps = np.asarray(rng.standard_normal(mean.shape[0]), dtype=np.float32)
                action = (mean + std * eps).reshape(self.action_shape)
                if self.squash:
                    action = np.asarray(self.policy.unscale_action(np.tanh(action)))
                elif self.clip:
                    action = np.clip(action, self.low, self.high)
                out.append(action)
        return np.stack(out)

    def _drawn_rows(
        self, observations: Sequence[Any], noise: Sequence[np.random.Generator | None]
    ) -> np.ndarray:
        """`__call__` through `gaussian_rows`: the draws row by row from each episode's
        generator, the arithmetic after them elementwise over all rows (IEEE, so each row's
        the same as alone)."""
        assert self.rows is not None
        stacked = np.stack([np.asarray(obs) for obs in observations])
        with th.no_grad():
            means, stds = self.rows(th.as_tensor(stacked).reshape((len(stacked), -1)).float())
        mean, std = means.numpy(), stds.numpy()
        drawn = _drawn(mean, std, noise)
        return self.finish(drawn.reshape((len(stacked), *self.action_shape)))

    def finish(self, actions: np.ndarray) -> np.ndarray:
        """The post-processing of drawn actions, elementwise: SAC's tanh and unscaling, or
        the clipping to the action bounds (none with `raw_actions`)."""
        if self.squash:
            return np.asarray(self.policy.unscale_action(np.tanh(actions)))
        if self.clip:
            return np.clip(actions, self.low, self.high)
        return actions

    def finish_key(self) -> tuple[Any, ...]:
        """Equal for two instances whose `finish` is the same elementwise function."""
        return _finish_key(self.squash, self.clip, self.low, self.high)


class _Lane:
    """One env playing its episodes one after another, in step with the other lanes."""

    def __init__(self, env: gym.Env[Any, Any], episodes: Sequence[_Episode]) -> None:
        self.env = env
        # Its env source; in an evaluation of several evaluators together, the pair
        # (`owner`, source), `owner` indexing the evaluators.
        self.source: Hashable = episodes[0].source
        self.owner = 0
        self.queue = list(reversed(episodes))
        self.obs: Any = None
        self.episode: _Episode | None = None
        self.tally: _Tally | None = None
        self.noise: np.random.Generator | None = None

    def start_next(self, components: Sequence[str]) -> bool:
        """Reset for the next episode; False when none is left."""
        if not self.queue:
            return False
        self.episode = self.queue.pop()
        self.obs, _ = self.env.reset(seed=self.episode.seed)
        self.tally = _Tally(components)
        self.noise = action_noise(self.episode.seed)
        return True

    def step(self, action: np.ndarray) -> bool:
        """Step the env; True when the episode ended."""
        assert self.tally is not None
        self.obs, reward, terminated, truncated, info = self.env.step(action)
        self.tally.add(reward, info)
        return bool(terminated or truncated)


def env_memoryless(env: gym.Env[Any, Any] | None) -> bool:
    """Whether an episode on `env` depends on its reset seed alone: the env's own (as
    Gymnasium's `reset(seed=...)` promises) and its filter's, if the filter says so (an
    env without RTA, or None, is)."""
    while isinstance(env, gym.Wrapper):
        if isinstance(env, RTAWrapper):
            return memoryless(env.rta)
        env = env.env
    return True


class Evaluator:
    """Evaluation episodes of one frozen policy for one or more runs that differ only by RTA.

    Each run gets `episodes` episodes with its RTA (if it has one) followed by as many
    without, all on the same seeds. The episodes without RTA do not depend on the run, so
    they are played once and labelled for each run.

    Batched (the default), all episodes of an evaluation play side by side: their envs step
    in lockstep, the policy computes the actions of all of them in one call per step, and an
    episode that ends drops out. Each episode resets its own env instance with its own seed,
    except those of a filter that is not `memoryless` (the ASIFs, whose QP solver keeps its
    warm start): they play one after another on the run's one instance, in the order the
    sequential evaluation plays them, or, vectorised, side by side on that instance's
    filter, which then sees its calls that use its memory in that order
    (`rta.batch.OrderedRows`). The rows are byte-identical to the sequential ones.

    Args:
        labels: identity columns of each run's rows.
        rta_envs: per run, a factory of its env under its enabled RTA wrapper (None: a run
            without RTA); the envs it builds may share one `memoryless` filter.
        plain_env: a factory of the same env without any RTA.
        seed_offset: first evaluation seed (see `evaluation_seeds`).
        raw_actions: step the envs with the policy's unclipped deterministic action, so a
            filter sees the raw desired action (ACT3's semantics: an ASIF then counts a
            clipped action as an intervention, and `correction` includes the clipping);
            False steps them with SB3's `predict`, clipped to the action bounds. The plant
            clips either way, so episodes without RTA are the same.
        batched: play the episodes side by side; False plays them one after another.
        noise: the noise setting the envs play under, recorded in every row (None: the
            nominal evaluation, whose rows have no noise columns).
        actions: "deterministic" (the policy's deterministic action) or "sampled" (drawn
            from its Gaussian with each episode's `action_noise`; see `_SampledActions`),
            recorded in every row.
        vectorised: with `batched`, step the episodes as arrays when every env source
            has a vector form on one shared plant (`vector_eval`); the rows are the same.
        forward: with `batched`, "per_row" (each observation through the policy alone,
            bitwise) or "batched" (one forward pass per lockstep; see `EvalConfig.forward`).
    """

    def __init__(
        self,
        labels: Sequence[RunLabels],
        rta_envs: Sequence[EnvFactory | None],
        plain_env: EnvFactory,
        seed_offset: int,
        raw_actions: bool = False,
        batched: bool = True,
        noise: NoiseLevel | None = None,
        actions: str = DETERMINISTIC_ACTIONS,
        vectorised: bool = True,
        forward: str = PER_ROW_FORWARD,
    ) -> None:
        if len(labels) != len(rta_envs) or not labels:
            raise ValueError("Evaluator needs one env factory (or None) per run label")
        if actions not in (DETERMINISTIC_ACTIONS, SAMPLED_ACTIONS):
            raise ValueError(f"actions must be deterministic or sampled, got {actions!r}")
        self.actions = actions
        self.labels = tuple(labels)
        self.factories = (plain_env, *rta_envs)
        self.seed_offset = seed_offset
        self.raw_actions = raw_actions
        self.batched = batched
        self.noise = noise
        # Per env source, its instances; the first is the one sequential evaluation uses.
        self._envs: list[list[gym.Env[Any, Any]]] = [
            [factory()] if factory is not None else [] for factory in self.factories
        ]
        self.components = tuple(reward_terms(self._envs[_PLAIN][0]))
        self.seconds = 0.0
        self.vectorised = vectorised
        self.forward = forward
        self._vector: dict[tuple[Hashable, ...], Any] = {}

    _ADDED_SINCE_FIRST_CHECKPOINTS: ClassVar[dict[str, Any]] = {
        "vectorised": True,
        "forward": PER_ROW_FORWARD,
    }
    """Attributes newer than the first checkpoints, with values that give the rows the code
    that wrote such a checkpoint gave (vectorised evaluation's rows are byte-identical to
    sequential ones; `per_row` is the forward pass of that code)."""

    def __getstate__(self) -> dict[str, Any]:
        # The vector forms are a cache, rebuilt on first use: checkpoints leave them out.
        return {key: value for key, value in self.__dict__.items() if key != "_vector"}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update({**self._ADDED_SINCE_FIRST_CHECKPOINTS, **state, "_vector": {}})

    @classmethod
    def for_runs(
        cls,
        configs: Sequence[RunConfig],
        raw_actions: bool = False,
        noise: NoiseConfig | None = None,
    ) -> Evaluator:
        """The evaluator of runs sharing one policy (they differ only by RTA), with the
        first run's env, seeds and `evaluation.batched`; under the noise setting `noise`
        (see `factory.noisy_plant`) when given, its filters keeping the nominal model."""
        first = configs[0]
        plant = None if noise is None else noisy_plant(first, noise)
        return cls(
            [RunLabels.of(c) for c in configs],
            [None if c.rta == NO_RTA else _RTAEnvs(c, plant) for c in configs],
            plant or functools.partial(make_plain_env, first),
            first.evaluation.seed_offset,
            raw_actions=raw_actions,
            batched=first.evaluation.batched,
            noise=None if noise is None else noise.level(),
            actions=first.evaluation.actions,
            vectorised=first.evaluation.vectorised,
            forward=first.evaluation.forward,
        )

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
        jobs = self._jobs(episodes, without_rta)
        try:
            play = self._play_batched if self.batched else self._play_sequential
            rows = play(model, jobs, phase, timestep)
        finally:
            self.seconds += time.perf_counter() - start
        return self._per_run(jobs, rows)

    def _jobs(self, episodes: int, without_rta: bool) -> list[list[_Episode]]:
        """The episodes to play, per env source: those without RTA first, then each run's
        with its RTA (empty for a run without one)."""
        seeds = evaluation_seeds(self.seed_offset, episodes)
        plain = [
            _Episode(_PLAIN, self.labels[0], False, i, seed)
            for i, seed in enumerate(seeds)
            if without_rta
        ]
        with_rta = [
            [_Episode(k + 1, labels, True, i, seed) for i, seed in enumerate(seeds)]
            if self.factories[k + 1] is not None
            else []
            for k, labels in enumerate(self.labels)
        ]
        return [plain, *with_rta]

    def _per_run(
        self, jobs: Sequence[Sequence[_Episode]], rows: dict[_Episode, EpisodeRow]
    ) -> list[list[EpisodeRow]]:
        """What `evaluate` returns, from the played `rows` of `jobs`."""
        plain, *with_rta = jobs
        shared = [rows[e] for e in plain]
        return [
            [*(rows[e] for e in own), *(dataclasses.replace(r, rta=labels.rta) for r in shared)]
            for labels, own in zip(self.labels, with_rta, strict=True)
        ]

    def _filter_key(self, source: int) -> Hashable | None:
        """What the filter of env source `source` is built from (see `_RTAEnvs.key`), with
        the evaluation's noise setting; None for the source without RTA."""
        factory = self.factories[source]
        if not isinstance(factory, _RTAEnvs):
            return None
        return (factory.key(), self.noise)

    def _env(self, source: int, slot: int) -> gym.Env[Any, Any]:
        """Instance `slot` of the env source `source`, built when first needed."""
        pool = self._envs[source]
        factory = self.factories[source]
        assert factory is not None
        while len(pool) <= slot:
            pool.append(factory())
        return pool[slot]

    def _play_sequential(
        self, model: BaseAlgorithm, jobs: Sequence[Sequence[_Episode]], phase: str, timestep: int
    ) -> dict[_Episode, EpisodeRow]:
        rows = {}
        sampler = (
            _SampledActions(model, self.raw_actions) if self.actions == SAMPLED_ACTIONS else None
        )
        for episodes in jobs:
            for episode in episodes:
                env = self._env(episode.source, 0)
                obs, _ = env.reset(seed=episode.seed)
                noise = action_noise(episode.seed)
                tally = _Tally(self.components)
                done = False
                while not done:
                    action = (
                        self._action(model, obs) if sampler is None else sampler([obs], [noise])[0]
                    )
                    obs, reward, terminated, truncated, info = env.step(action)
                    tally.add(reward, info)
                    done = terminated or truncated
                rows[episode] = tally.row(episode, phase, timestep, self.noise, self.actions)
        return rows

    def _play_batched(
        self, model: BaseAlgorithm, jobs: Sequence[Sequence[_Episode]], phase: str, timestep: int
    ) -> dict[_Episode, EpisodeRow]:
        sources = tuple(sorted(episodes[0].source for episodes in jobs if episodes))
        plan = self._vector_plan(sources) if self.vectorised else None
        lanes = self._lanes(jobs, plan.ordered if plan is not None else None)
        policy = self._policy(model)
        make_row, scalar_row = self._row_makers(phase, timestep)
        if plan is not None:
            from rta_ablation.training.vector_eval import play_vectorised

            return play_vectorised(lanes, plan, self.components, policy, make_row, scalar_row)
        active = [lane for lane in lanes if lane.start_next(self.components)]
        rows: dict[_Episode, EpisodeRow] = {}
        while active:
            still = []
            for lane, action in zip(active, policy(active), strict=True):
                if lane.step(action):
                    assert lane.episode is not None
                    rows[lane.episode] = scalar_row(lane)
                    if not lane.start_next(self.components):
                        continue
                still.append(lane)
            active = still
        return rows

    def _lanes(
        self, jobs: Sequence[Sequence[_Episode]], ordered: Callable[[int], bool] | None
    ) -> list[_Lane]:
        """The lanes that play `jobs` side by side; `ordered(source)`: whether a vector plan
        steps the source's episodes as arrays under a filter with memory (None: no plan)."""
        lanes = []
        for episodes in jobs:
            if not episodes:
                continue
            source = episodes[0].source
            if env_memoryless(self._env(source, 0)):
                lanes += [_Lane(self._env(source, i), [e]) for i, e in enumerate(episodes)]
            elif ordered is not None and ordered(source):
                # Side by side on the source's one filter, which orders their use of its
                # memory (`rta.batch.OrderedRows`); its env only resets each episode.
                lanes += [_Lane(self._env(source, 0), [e]) for e in episodes]
            else:
                lanes.append(_Lane(self._env(source, 0), episodes))
        return lanes

    def _policy(self, model: BaseAlgorithm) -> Callable[[Sequence[_Lane]], np.ndarray]:
        """The actions of running lanes (k × action), as this evaluator's setting computes
        them."""
        batched = self.forward == BATCHED_FORWARD
        if self.actions == SAMPLED_ACTIONS:
            sampler = _SampledActions(model, self.raw_actions, batched)

            def policy(lanes: Sequence[_Lane]) -> np.ndarray:
                return sampler([lane.obs for lane in lanes], [lane.noise for lane in lanes])

            return policy
        row_actions = self._row_actions(model)
        assert row_actions is not None

        def deterministic(lanes: Sequence[_Lane]) -> np.ndarray:
            return row_actions([lane.obs for lane in lanes])

        return deterministic

    def _row_actions(self, model: BaseAlgorithm) -> _RowActions | None:
        """The deterministic actions of this evaluator's setting; None under sampled
        actions."""
        if self.actions == SAMPLED_ACTIONS:
            return None
        return _RowActions(model, self.raw_actions, self.forward == BATCHED_FORWARD)

    def _row_makers(
        self, phase: str, timestep: int
    ) -> tuple[Callable[[_Lane, dict[str, Any]], EpisodeRow], Callable[[_Lane], EpisodeRow]]:
        """The row of a lane's finished episode: from a vector plan's sums' fields, and
        from the lane's own tally."""

        def make_row(lane: _Lane, fields: dict[str, Any]) -> EpisodeRow:
            assert lane.episode is not None
            return episode_row(lane.episode, fields, phase, timestep, self.noise, self.actions)

        def scalar_row(lane: _Lane) -> EpisodeRow:
            assert lane.episode is not None and lane.tally is not None
            return lane.tally.row(lane.episode, phase, timestep, self.noise, self.actions)

        return make_row, scalar_row

    def _vector_plan(self, sources: tuple[int, ...]) -> Any:
        """The `vector_eval.VectorPlan` of the env sources `sources`, built once per set of
        sources and kept (it holds the vector plant); None when they have none."""
        from rta_ablation.training.vector_eval import vector_plan

        if sources not in self._vector:
            self._vector[sources] = vector_plan({i: self._env(i, 0) for i in sources})
        return self._vector[sources]

    def _action(self, model: BaseAlgorithm, obs: Any) -> np.ndarray:
        if not self.raw_actions:
            action, _ = model.predict(obs, deterministic=True)
            return np.asarray(action)
        policy = model.policy
        tensor, _ = policy.obs_to_tensor(obs)
        with th.no_grad():
            raw = policy._predict(tensor, deterministic=True)
        space = self._envs[_PLAIN][0].action_space
        # A squashing policy (SAC) already maps into the bounds: unscale as `predict` does.
        if getattr(policy, "squash_output", False):
            return np.asarray(policy.unscale_action(raw.cpu().numpy())).reshape(space.shape)
        return raw.cpu().numpy().reshape(space.shape)


def _joint_policy(
    pairs: Sequence[tuple[Evaluator, BaseAlgorithm]],
) -> Callable[[Sequence[_Lane]], np.ndarray]:
    """The actions of a joint evaluation's running lanes: each owner's policy on its own
    lanes' observations, in their order (the batch it computes alone).

    With deterministic actions the observations are stacked once for all owners, each
    owner's forward pass takes a copy of its rows of them, and the post-processing,
    elementwise, runs once over all rows when the owners' is the same function: every
    action is bitwise the owner's alone, without an owner's per-call work for each of them.
    """
    stacked = _stacked_policy(pairs)
    if stacked is not None:
        return stacked
    policies: list[Callable[[Sequence[_Lane]], np.ndarray]] = []

    def each(running: Sequence[_Lane]) -> np.ndarray:
        if not policies:  # built only where needed: the deterministic path has its own
            policies.extend(e._policy(model) for e, model in pairs)
        out: list[Any] = [None] * len(running)
        for owner, where in _owners(running).items():
            actions = policies[owner]([running[i] for i in where])
            for i, action in zip(where, actions, strict=True):
                out[i] = action
        return np.stack(out)

    actors = [e._row_actions(model) for e, model in pairs]
    rows = [actor for actor in actors if actor is not None]
    if len(rows) != len(actors):
        return each
    one_finish = len({actor.finish_key() for actor in rows}) == 1

    def deterministic(running: Sequence[_Lane]) -> np.ndarray:
        observations = [np.asarray(lane.obs) for lane in running]
        if len({obs.dtype for obs in observations}) != 1:
            return each(running)  # an owner's rows of one stack could change dtype
        stacked = np.stack(observations)
        raw: np.ndarray | None = None
        owners = {owner: _rows(where) for owner, where in _owners(running).items()}
        for owner, where in owners.items():
            # A copy: a batched matrix product of a view into the joint stack can round
            # differently from one of the owner's own stack (MKL's kernels depend on where
            # the rows sit in memory).
            block = rows[owner].forward(stacked[where].copy())
            if raw is None:
                raw = np.empty((len(running), *block.shape[1:]), dtype=block.dtype)
            elif block.dtype != raw.dtype:
                raise TypeError("the owners' policies give actions of different dtypes")
            raw[where] = block
        assert raw is not None
        if one_finish:
            return rows[0].finish(raw)
        out = np.empty_like(raw)
        for owner, where in owners.items():
            out[where] = rows[owner].finish(raw[where])
        return out

    return deterministic


def _stacked_policy(
    pairs: Sequence[tuple[Evaluator, BaseAlgorithm]],
) -> Callable[[Sequence[_Lane]], np.ndarray] | None:
    """With `forward: batched` for every owner, the actions of a joint evaluation's running
    lanes from one forward pass of all the owners' policies stacked (`sb3_hooks.
    stacked_actions`, `stacked_gaussians`: one batched product per layer for every owner's
    rows, in place of one pass per owner), each owner's post-processing and each lane's own
    noise as alone. Not bitwise an owner's batch alone (the products round differently),
    as `batched` is not the rows'. None where the owners differ in forward mode, action
    reading or architecture, or have no stacked form: `_joint_policy` then runs them one
    owner at a time."""
    evaluators = [e for e, _ in pairs]
    readings = {e.actions for e in evaluators}
    if len(pairs) < 2 or len(readings) != 1:
        return None
    if any(e.forward != BATCHED_FORWARD for e in evaluators):
        return None
    policies = [model.policy for _, model in pairs]
    shapes = {(p.observation_space.shape, p.action_space.shape) for p in policies}
    if len(shapes) != 1:
        return None
    ((obs_shape, action_shape),) = shapes
    size = int(np.prod(obs_shape or ()))
    shape: tuple[int, ...] = tuple(action_shape or ())
    count = len(pairs)
    if readings == {SAMPLED_ACTIONS}:
        gaussians = stacked_gaussians(policies)
        if gaussians is None:
            return None
        samplers = [_SampledActions(m, e.raw_actions, batched=True) for e, m in pairs]
        return _StackedLanes(count, size, shape, samplers).drawn(gaussians)
    actions = stacked_actions(policies)
    if actions is None:
        return None
    finishers = [_RowActions(m, e.raw_actions, batched=True) for e, m in pairs]
    return _StackedLanes(count, size, shape, finishers).deterministic(actions)


class _StackedLanes:
    """`_stacked_policy`'s per-lockstep work: the owners' rows stacked for one forward
    pass, and each owner's post-processing of its actions."""

    def __init__(
        self,
        count: int,
        size: int,
        action_shape: tuple[int, ...],
        finishers: Sequence[_RowActions | _SampledActions],
    ) -> None:
        self.count, self.size, self.action_shape = count, size, action_shape
        self.finishers = finishers
        self.one_finish = len({f.finish_key() for f in finishers}) == 1

    def stack(self, running: Sequence[_Lane]) -> tuple[th.Tensor, np.ndarray, np.ndarray]:
        """The owners' rows as a count × rows × features stack (zero rows pad the owners
        with fewer lanes), with each lane's owner and slot in it."""
        n = len(running)
        owners = np.fromiter((lane.owner for lane in running), dtype=np.intp, count=n)
        counts = np.bincount(owners, minlength=self.count)
        order = np.argsort(owners, kind="stable")
        slots = np.empty_like(owners)
        slots[order] = np.arange(n) - np.repeat(np.cumsum(counts) - counts, counts)
        x = np.zeros((self.count, int(counts.max()), self.size), dtype=np.float32)
        observations = np.stack([np.asarray(lane.obs) for lane in running])
        x[owners, slots] = observations.reshape(n, self.size)
        return th.from_numpy(x), owners, slots

    def finish(self, raw: np.ndarray, owners: np.ndarray) -> np.ndarray:
        """Each owner's post-processing of its rows (once over all when it is the same)."""
        raw = raw.reshape((len(owners), *self.action_shape))
        if self.one_finish:
            return self.finishers[0].finish(raw)
        out = np.empty_like(raw)
        for owner in np.unique(owners):
            where = owners == owner
            out[where] = self.finishers[owner].finish(raw[where])
        return out

    def deterministic(
        self, actions: Callable[[th.Tensor], th.Tensor]
    ) -> Callable[[Sequence[_Lane]], np.ndarray]:
        def policy(running: Sequence[_Lane]) -> np.ndarray:
            x, owners, slots = self.stack(running)
            with th.no_grad():
                out = actions(x).numpy()
            return self.finish(out[owners, slots], owners)

        return policy

    def drawn(
        self, gaussians: Callable[[th.Tensor], tuple[th.Tensor, th.Tensor]]
    ) -> Callable[[Sequence[_Lane]], np.ndarray]:
        def policy(running: Sequence[_Lane]) -> np.ndarray:
            x, owners, slots = self.stack(running)
            with th.no_grad():
                means, stds = gaussians(x)
            mean, std = means.numpy()[owners, slots], stds.numpy()[owners, slots]
            return self.finish(_drawn(mean, std, [lane.noise for lane in running]), owners)

        return policy


def _rows(positions: list[int]) -> slice | list[int]:
    """`positions` as a slice when they are consecutive (a view, not a copy)."""
    if positions[-1] - positions[0] + 1 == len(positions):
        return slice(positions[0], positions[-1] + 1)
    return positions


def _owners(running: Sequence[_Lane]) -> dict[int, list[int]]:
    """The positions of each owner's lanes among `running`, in order."""
    positions: dict[int, list[int]] = {}
    for i, lane in enumerate(running):
        positions.setdefault(lane.owner, []).append(i)
    return positions


def evaluate_together(
    pairs: Sequence[tuple[Evaluator, BaseAlgorithm]],
    phase: str,
    timestep: int,
    episodes: int,
    without_rta: bool = True,
) -> list[list[list[EpisodeRow]]]:
    """Per (evaluator, model) pair, what `evaluator.evaluate(model, phase, timestep,
    episodes, without_rta)` returns, every pair's episodes stepped side by side in one
    vectorised evaluation: the seeds of a group (`training.group`), which evaluate at the
    same steps.

    Each pair's lanes step in the same locksteps as they would alone, its policy computes
    the actions of its own running lanes in one call per lockstep (with `forward: per_row`
    each row on its own, bitwise as alone), and each filter's vector form decides its own
    rows: so every row is byte-identical to the pair's evaluation alone. With `forward:
    batched` for every pair the pairs' policies run as one stacked forward pass per lockstep
    (`_stacked_policy`), whose products round differently from one pair's batch alone: the
    rows then differ from the pair's alone in the last bits, as `batched` rows differ from
    `per_row` ones. What the pairs
    share is each lockstep's vector step of the plant, the filters' array arithmetic over
    more rows at once and the bookkeeping. Pairs that cannot share one vector plan (an
    evaluator not batched and vectorised, envs without a vector form or on different
    plants, different reward terms, two evaluators with the same run labels) are evaluated
    one after another, as alone. The wall time is shared equally between the evaluators'
    `seconds`.
    """
    evaluators = [evaluator for evaluator, _ in pairs]
    first = evaluators[0] if evaluators else None
    joint = (
        first is not None
        and len(pairs) > 1
        and len({id(e) for e in evaluators}) == len(evaluators)
        and all(e.batched and e.vectorised for e in evaluators)
        and all(e.components == first.components for e in evaluators)
        # Rows are kept by episode, and equal labels would make equal episodes.
        and len({e.labels for e in evaluators}) == len(evaluators)
    )
    if not joint:
        return [e.evaluate(model, phase, timestep, episodes, without_rta) for e, model in pairs]
    assert first is not None
    from rta_ablation.training.vector_eval import play_vectorised, vector_plan

    start = time.perf_counter()
    jobs = [e._jobs(episodes, without_rta) for e in evaluators]
    keys = tuple(
        (owner, episodes_[0].source)
        for owner, owner_jobs in enumerate(jobs)
        for episodes_ in owner_jobs
        if episodes_
    )
    cache_key = ("together", *(id(e) for e in evaluators), keys)
    if cache_key not in first._vector:
        first._vector[cache_key] = vector_plan(
            {key: evaluators[key[0]]._env(key[1], 0) for key in keys},
            {key: evaluators[key[0]]._filter_key(key[1]) for key in keys},
        )
    plan = first._vector[cache_key]
    if plan is None:
        return [e.evaluate(model, phase, timestep, episodes, without_rta) for e, model in pairs]
    try:
        lanes: list[_Lane] = []
        for owner, (e, owner_jobs) in enumerate(zip(evaluators, jobs, strict=True)):

            def ordered(source: int, owner: int = owner) -> bool:
                return bool(plan.ordered((owner, source)))

            for lane in e._lanes(owner_jobs, ordered):
                lane.owner, lane.source = owner, (owner, lane.source)
                lanes.append(lane)
        makers = [e._row_makers(phase, timestep) for e in evaluators]
        policy = _joint_policy(pairs)
        rows = play_vectorised(
            lanes,
            plan,
            first.components,
            policy,
            lambda lane, fields: makers[lane.owner][0](lane, fields),
            lambda lane: makers[lane.owner][1](lane),
        )
    finally:
        share = (time.perf_counter() - start) / len(evaluators)
        for e in evaluators:
            e.seconds += share
    return [e._per_run(owner_jobs, rows) for e, owner_jobs in zip(evaluators, jobs, strict=True)]


def evaluate_under_noise(
    configs: Sequence[RunConfig],
    model: BaseAlgorithm,
    settings: Sequence[NoiseConfig],
    episodes: int,
    raw_actions: bool = False,
    without_rta: bool = True,
) -> tuple[list[list[EpisodeRow]], float]:
    """The final evaluation of runs sharing one policy repeated under each noise setting.

    Args:
        configs: the runs (see `Evaluator.for_runs`).
        model: their policy.
        settings: the noise settings, in order.
        episodes: episodes per mode and setting (the seeds of the nominal evaluation).
        raw_actions: see `Evaluator`.
        without_rta: also play the episodes without the RTA.

    Returns:
        Per run, its rows (setting after setting), and the evaluations' wall time (s).
    """
    per_run: list[list[EpisodeRow]] = [[] for _ in configs]
    seconds = 0.0
    for setting in settings:
        evaluator = Evaluator.for_runs(configs, raw_actions=raw_actions, noise=setting)
        found = evaluator.evaluate(model, "final", model.num_timesteps, episodes, without_rta)
        for stored, rows in zip(per_run, found, strict=True):
            stored.extend(rows)
        seconds += evaluator.seconds
    return per_run, seconds


class _RTAEnvs:
    """Builds a run's env under its RTA: a new filter each time, unless it is memoryless (one
    instance then serves every env; building a docking filter costs tens of milliseconds).
    The filter wraps `plant`'s envs when given (see `make_rta_env`)."""

    def __init__(self, config: RunConfig, plant: EnvFactory | None = None) -> None:
        self.config = config
        self.plant = plant
        self.shared: RTAFilter | None = None

    def key(self) -> str:
        """The settings the run's filter is built from (`make_rta_env`: the filter, its
        profile and parameters, the nominal env that is its model, the modules imported
        first), equal for two runs whose filters are built alike."""
        c = self.config
        parts = (c.env, c.task_variant, c.env_overrides, c.rta, c.rta_profile, c.rta_params)
        return repr((*parts, tuple(c.imports)))

    def __call__(self) -> gym.Env[Any, Any]:
        env = make_rta_env(self.config, self.shared, plant=self.plant)
        assert isinstance(env, RTAWrapper)  # only built for runs with an RTA
        if memoryless(env.rta):
            self.shared = env.rta
        return env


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
        noisy: evaluators of the same runs under noise settings (`Evaluator.for_runs` with
            `noise`), each also played at every evaluation point, after the nominal one;
            their rows are kept apart (`noise_rows`) and do not enter the logged summary.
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
        noisy: Sequence[Evaluator] = (),
    ) -> None:
        super().__init__(verbose=0)
        self.progress_file = progress_file
        self.progress_every_s = progress_every_s
        self._last_progress = -float("inf")
        self.evaluator = evaluator
        self.noisy = tuple(noisy)
        self.noise_rows: list[list[EpisodeRow]] = [[] for _ in evaluator.labels]
        self.every = every
        self.episodes = episodes
        self.total_timesteps = total_timesteps
        self.log_every_s = log_every_s
        self.rows: list[list[EpisodeRow]] = [[] for _ in evaluator.labels]
        self._next = 0 if at_start else every
        self._started = time.perf_counter()
        self._last_log = -float("inf")
        self._elapsed_before = 0.0

    def resume_at(self, elapsed_s: float) -> None:
        """Go on in this process after `elapsed_s` of wall time in earlier ones (a
        training resumed from its checkpoint): progress and ETA count them."""
        self._elapsed_before = elapsed_s
        self._last_progress = self._last_log = -float("inf")

    def _on_training_start(self) -> None:
        self._started = time.perf_counter() - self._elapsed_before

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

    def due(self) -> bool:
        """Whether an evaluation is due at the model's step (at least `every` steps since the
        last one)."""
        return bool(self.model.num_timesteps >= self._next)

    def _maybe_evaluate(self, final: bool) -> None:
        if not self.due():
            return
        t = self.model.num_timesteps
        self.record(t, self.evaluator.evaluate(self.model, "train", t, self.episodes), final)

    def record(self, t: int, per_run: list[list[EpisodeRow]], final: bool = False) -> None:
        """Keep the nominal rows `per_run` of the evaluation due at step `t` (played here,
        or together with other trainings' by `evaluate_together`), play the evaluations
        under noise, and log."""
        for stored, rows in zip(self.rows, per_run, strict=True):
            stored.extend(rows)
        for evaluator in self.noisy:
            found = evaluator.evaluate(self.model, "train", t, self.episodes)
            for stored, rows in zip(self.noise_rows, found, strict=True):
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

    @property
    def seconds(self) -> float:
        """Wall time spent in evaluations so far (s), under noise included."""
        return self.evaluator.seconds + sum(e.seconds for e in self.noisy)

    def _log_progress(self, t: int, now: float, summary: dict[str, float]) -> None:
        elapsed = now - self._started
        rate = t / max(elapsed - self.seconds, 1e-9)
        eta = f"{max(self.total_timesteps - t, 0) * elapsed / t:.0f}s" if t > 0 else "?"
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
