"""Cost model of a grid: CPU time per training, split into updates, rollouts and evaluation.

A training's work is counted from its config alone (environment steps, optimizer steps,
evaluation steps per mode); its cost is that work priced with per-unit CPU costs measured on
a machine (`rta_ablation.experiment.calibration`). The wall time of a grid for N workers is
the runner's schedule replayed with those costs: trainings in plan order, each on the first
free worker. Nothing here trains or times anything.
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import NamedTuple, TypeVar

from rta_ablation.errors import UserError
from rta_ablation.experiment.grid import NO_RTA, GridBlock, Plan, Training
from rta_ablation.experiment.groups import Task, group_tasks
from rta_ablation.rows import DETERMINISTIC_ACTIONS
from rta_ablation.training.config import PER_ROW_FORWARD as PER_ROW
from rta_ablation.training.config import RunConfig
from rta_ablation.training.configurations import get_configuration

UPDATE_KINDS = ("ppo_sb3", "ppo_spinup_actor", "ppo_spinup_critic", "sac")
"""Optimizer steps the model prices: one minibatch step of SB3's PPO (joint actor-critic
loss), one full-batch actor step and one critic step of Spinning Up's PPO, one SAC gradient
step (actor, both critics, entropy coefficient and target update)."""

_T = TypeVar("_T")

CALIBRATED_NET_ARCH = (64, 64)
"""Hidden layers of the networks the calibration times (every preset's)."""


STACKED_UPDATE_SPEEDUP = ((1, 1.0), (2, 1.55), (4, 1.85), (8, 2.2))
"""(K, speed-up per agent-update) of K SAC agents' gradient steps stacked in one process
(`training.stacked_sac`) over K lean updates: medians measured by
`benchmarks/bench_seed_batching.py` on the 2-core machines (docs/training.md, "Seeds
trained together"); between two K linear, beyond the last as the last."""


GROUP_EVAL = 8
"""Trainings whose evaluations the calibration times together (`vector_group_step`), as a
group of seeds (the default `seeds_per_process`) plays them."""


def stacked_speedup(k: int) -> float:
    """The speed-up of a SAC training's gradient steps in a group of `k` (1: alone)."""
    points = STACKED_UPDATE_SPEEDUP
    if k <= points[0][0]:
        return points[0][1]
    for (k0, s0), (k1, s1) in itertools.pairwise(points):
        if k <= k1:
            return s0 + (s1 - s0) * (k - k0) / (k1 - k0)
    return points[-1][1]


class CostModelError(UserError, ValueError):
    """A cost model input is out of range, or a cost the calibration did not measure."""


@dataclass(frozen=True)
class LinearCost:
    """CPU seconds of one optimizer step on a batch: `fixed_s + per_sample_s × samples`."""

    fixed_s: float
    per_sample_s: float

    def __call__(self, samples: int) -> float:
        """CPU seconds of one step on `samples` samples."""
        return self.fixed_s + self.per_sample_s * samples


@dataclass(frozen=True)
class StepCosts:
    """Per-unit CPU costs of one machine (seconds).

    Attributes:
        rollout_step: `"<algo>/<env>"` → one training step without RTA: the env step, the
            policy forward pass, SB3's buffer and callbacks.
        warmup_step: `"<env>"` → one SAC warm-up step (uniform random action) without RTA.
        eval_step: `"<algo>/<env>"` → one evaluation step without RTA, played alone (the
            sequential evaluation): the env step, the deterministic forward pass and the
            episode bookkeeping.
        filter_step: `"<env>/<filter>"` → what the filter's RTA wrapper adds to one step,
            in training and in evaluation alike.
        update: an `UPDATE_KINDS` name → the cost of one such optimizer step.
        setup_s: per training: building the model and envs, saving the run folder.
        eval_call: `"<algo>/<env>"` → the part of `eval_step` that a batched evaluation
            pays once per lockstep rather than once per episode (the policy call's fixed
            cost); a batched lockstep of w episodes costs `eval_call + w × (eval_step −
            eval_call)`.
        shared_lane: `"<env>/<filter>"` of the filters that are not `memoryless`: a batched
            evaluation plays their episodes one after another on one env (see `Evaluator`),
            unless it steps them as arrays (a `vector_step` for the mode).
        vector_step: `"<algo>/<env>/<filter>"` (`none` without RTA) → one episode step of a
            vectorised evaluation (`evaluation.vectorised`) of that mode, its lockstep's
            shared part included, timed on a batch of `EVAL_BATCH` episodes; only the modes
            that step as arrays (a filter that is memoryless or guards its memory, on an
            env with a vector form); a key
            ending in `/batched` is the same with `evaluation.forward: batched`.
        vector_group_step: the same keys (SAC only) → one episode step of `GROUP_EVAL`
            trainings' vectorised evaluations played together, as a group of seeds plays
            them (`evaluation.evaluate_together`), `EVAL_BATCH` episodes each.
    """

    rollout_step: Mapping[str, float]
    warmup_step: Mapping[str, float]
    eval_step: Mapping[str, float]
    filter_step: Mapping[str, float]
    update: Mapping[str, LinearCost]
    setup_s: float
    eval_call: Mapping[str, float] = field(default_factory=dict)
    shared_lane: frozenset[str] = frozenset()
    vector_step: Mapping[str, float] = field(default_factory=dict)
    vector_group_step: Mapping[str, float] = field(default_factory=dict)

    def rollout(self, algo: str, env: str) -> float:
        """One training step of `algo` on `env` without RTA."""
        return _lookup(self.rollout_step, f"{algo}/{env}", "rollout step")

    def warmup(self, env: str) -> float:
        """One SAC warm-up step on `env` without RTA."""
        return _lookup(self.warmup_step, env, "SAC warm-up step")

    def evaluation(self, algo: str, env: str) -> float:
        """One evaluation step of `algo` on `env` without RTA."""
        return _lookup(self.eval_step, f"{algo}/{env}", "evaluation step")

    def call(self, algo: str, env: str) -> float:
        """What one lockstep of a batched evaluation of `algo` on `env` pays once."""
        return _lookup(self.eval_call, f"{algo}/{env}", "batched evaluation call")

    def vector(
        self, algo: str, env: str, filter_name: str, forward: str = "per_row"
    ) -> float | None:
        """One episode step of a vectorised evaluation of `algo` on `env` under
        `filter_name` with the policy's `forward` mode (`evaluation_mode`), or None
        where that mode does not step as arrays or was not measured."""
        return self.vector_step.get(f"{algo}/{env}/{filter_name}{mode_suffix(forward)}")

    def vector_in_group(
        self, algo: str, env: str, filter_name: str, forward: str, size: int
    ) -> float | None:
        """`vector` for a training whose evaluations are played together with those of the
        other `size` − 1 trainings of its group, or None where that mode does not step as
        arrays. With c₁ its step alone and c_G the step measured with `GROUP_EVAL`
        trainings together, a step is priced as a part p paid by each training plus a
        part f shared by the group, c(K) = p + f / K, the line through the two
        measurements; without a group measurement, as alone."""
        alone = self.vector(algo, env, filter_name, forward)
        key = f"{algo}/{env}/{filter_name}{mode_suffix(forward)}"
        together = self.vector_group_step.get(key)
        if alone is None or together is None or size <= 1:
            return alone
        shared = (alone - together) / (1.0 - 1.0 / GROUP_EVAL)
        return alone - shared + shared / size

    def filter(self, env: str, filter_name: str) -> float:
        """What `filter_name` adds to a step of `env` (0 for `none`)."""
        if filter_name == NO_RTA:
            return 0.0
        return _lookup(self.filter_step, f"{env}/{filter_name}", "filter step")

    def optimizer(self, kind: str, samples: int) -> float:
        """One optimizer step of `kind` on `samples` samples."""
        cost: LinearCost = _lookup(self.update, kind, "optimizer step")
        return cost(samples)


def _lookup(table: Mapping[str, _T], key: str, what: str) -> _T:
    try:
        return table[key]
    except KeyError:
        raise CostModelError(
            f"no calibrated cost of a {what} for {key!r} (calibrated: {sorted(table)}); "
            "recalibrate with `rta-ablate run GRID --dry-run --recalibrate`"
        ) from None


@dataclass(frozen=True)
class Assumptions:
    """What the model cannot count from a config, as named parameters.

    Attributes:
        episode_fraction: expected length of an evaluation episode as a share of the env's
            `max_steps`. 1 (default) is the upper bound: an agent that reaches its goal or
            leaves the safe set ends sooner; an agent that fails to dock runs to the limit.
        ppo_epoch_fraction: share of the PPO actor epochs that run before the KL stop
            (`target_kl`). 1 (default) is the upper bound. Spinning Up's style always runs
            every critic epoch; SB3's style stops its whole update. Runs without
            `target_kl` run every epoch whatever this is.
    """

    episode_fraction: float = 1.0
    ppo_epoch_fraction: float = 1.0

    def __post_init__(self) -> None:
        for name in ("episode_fraction", "ppo_epoch_fraction"):
            value = getattr(self, name)
            if not 0.0 < value <= 1.0:
                raise CostModelError(f"{name} must lie in (0, 1], got {value!r}")


class UpdateSteps(NamedTuple):
    """`steps` optimizer steps of one kind (`UPDATE_KINDS`) on `samples` samples each."""

    kind: str
    steps: float
    samples: int


class ModeSteps(NamedTuple):
    """Evaluation steps played under one filter (`none`: without RTA)."""

    filter: str
    steps: float


@dataclass(frozen=True)
class Work:
    """What one training does, counted from its config.

    Attributes:
        env: env short name.
        algo: `ppo` or `sac`.
        train_filter: the filter of the training env (`none` without RTA in training).
        steps: environment steps trained (SB3 trains whole rollouts: the budget rounded up).
        warmup_steps: of which SAC's uniform-random warm-up steps.
        updates: the optimizer steps.
        evaluation: evaluation steps per mode, periodic and final together (under noise too).
        eval_points: periodic evaluations (the final evaluation not counted).
        eval_episodes: episodes per mode of a periodic evaluation and of the final one.
        eval_repeats: how many times each periodic and each final evaluation is played:
            once nominal, plus once per noise setting (`evaluation.noise`; periodic ones
            only with `evaluation.noise_periodic`).
        episode_steps: the expected length of an evaluation episode (steps).
        batched: the evaluations play their episodes side by side (`evaluation.batched`).
        vectorised: with `batched`, they step as arrays where they can
            (`evaluation.vectorised`).
        forward: how the policy runs in a batched evaluation (`evaluation.forward`).
        actions: how it acts (`evaluation.actions`); sampled actions are priced by their
            own vector steps where the calibration measured them (SAC), else as
            deterministic ones.
        eval_calls: policy calls of all evaluations together; None counts them from the
            fields above (`evaluation_calls`), a number gives a run's actual count.
    """

    env: str
    algo: str
    train_filter: str
    steps: int
    warmup_steps: int
    updates: tuple[UpdateSteps, ...]
    evaluation: tuple[ModeSteps, ...]
    eval_points: int
    eval_episodes: tuple[int, int] = (0, 0)
    eval_repeats: tuple[int, int] = (1, 1)
    episode_steps: float = 0.0
    batched: bool = False
    eval_calls: float | None = None
    vectorised: bool = False
    forward: str = "per_row"
    actions: str = DETERMINISTIC_ACTIONS


def evaluation_mode(forward: str, actions: str = DETERMINISTIC_ACTIONS) -> str:
    """How an evaluation's policy runs, as the calibration keys its vector steps:
    `evaluation.forward`, after `sampled/` under sampled actions (`evaluation.actions`)."""
    return forward if actions == DETERMINISTIC_ACTIONS else f"{actions}/{forward}"


def mode_suffix(mode: str) -> str:
    """The calibration key's ending for an `evaluation_mode` ("" for the default)."""
    return "" if mode == PER_ROW else f"/{mode}"


@dataclass(frozen=True)
class Cost:
    """CPU seconds by phase.

    Attributes:
        updates_s: optimizer steps (PPO epochs, SAC gradient steps).
        rollouts_s: training env steps with the filter and the policy forward pass.
        evaluation_s: periodic and final evaluation episodes, with and without RTA.
        setup_s: building models and envs, saving run folders.
    """

    updates_s: float = 0.0
    rollouts_s: float = 0.0
    evaluation_s: float = 0.0
    setup_s: float = 0.0

    @property
    def total_s(self) -> float:
        """All phases."""
        return self.updates_s + self.rollouts_s + self.evaluation_s + self.setup_s

    def __add__(self, other: Cost) -> Cost:
        return Cost(
            self.updates_s + other.updates_s,
            self.rollouts_s + other.rollouts_s,
            self.evaluation_s + other.evaluation_s,
            self.setup_s + other.setup_s,
        )


@lru_cache(maxsize=256)
def evaluation_points(total_timesteps: int, rollout: int, every: int, at_start: bool) -> int:
    """Periodic evaluations of a training, replaying `PeriodicEvaluation`'s schedule.

    SB3 collects rollouts of `rollout` steps (PPO's `n_steps`, SAC's `train_freq`) while
    fewer than `total_timesteps` are done, so the callback sees the step counts 0, rollout,
    2·rollout, …, K·rollout (the last at the end of training). It evaluates at the first of
    those counts in each window [m·every, (m + 1)·every), from window 0 with `at_start`,
    else from window 1.
    """
    rollouts = math.ceil(total_timesteps / rollout)
    windows = {k * rollout // every for k in range(rollouts + 1)}
    return len(windows) if at_start else len(windows - {0})


def max_episode_steps(config: RunConfig) -> int:
    """The env's episode limit (`max_steps`) in a resolved run config."""
    steps = config.env_overrides.get("max_steps")
    if not isinstance(steps, int):
        raise CostModelError(
            f"env {config.env!r}: no integer `max_steps` among its parameters; the cost "
            "model needs the episode limit"
        )
    return steps


def training_work(configs: Sequence[RunConfig], assumptions: Assumptions | None = None) -> Work:
    """The work of one training whose agents are `configs` (they share the training, so
    they differ only by their RTA; each agent with an RTA adds one evaluation mode).

    Raises:
        CostModelError: no configs, or an env without an episode limit.
    """
    if not configs:
        raise CostModelError("a training needs at least one agent config")
    a = assumptions or Assumptions()
    c = configs[0]
    rollout = c.rollout_length
    steps = c.trained_timesteps
    rollouts = steps // rollout
    warmup = 0
    updates: list[UpdateSteps] = []
    if c.algo == "ppo":
        assert c.ppo is not None
        p = c.ppo
        epochs = rollouts * p.n_epochs
        actor_epochs = epochs * (a.ppo_epoch_fraction if p.target_kl is not None else 1.0)
        if p.style == "spinup":
            updates.append(UpdateSteps("ppo_spinup_actor", actor_epochs, p.n_steps))
            updates.append(UpdateSteps("ppo_spinup_critic", epochs, p.n_steps))
        else:
            batch = p.n_steps if p.batch_size is None else min(p.batch_size, p.n_steps)
            full, rest = divmod(p.n_steps, batch)
            updates.append(UpdateSteps("ppo_sb3", actor_epochs * full, batch))
            if rest:
                updates.append(UpdateSteps("ppo_sb3", actor_epochs, rest))
    else:
        assert c.sac is not None
        s = c.sac
        warm = s.learning_starts if s.start_steps is None else s.start_steps
        warmup = min(warm, steps)
        # SB3 trains after each rollout that ends past `learning_starts`.
        rounds = max(0, rollouts - s.learning_starts // s.train_freq)
        updates.append(UpdateSteps("sac", float(rounds * s.gradient_steps), s.batch_size))
    e = c.evaluation
    points = evaluation_points(c.total_timesteps, rollout, e.every, e.at_start)
    repeats = (1 + len(e.noise) if e.noise_periodic else 1, 1 + len(e.noise))
    episodes = points * e.episodes * repeats[0] + e.final_episodes * repeats[1]
    episode_steps = a.episode_fraction * max_episode_steps(c)
    per_mode = episodes * episode_steps
    modes = [ModeSteps(NO_RTA, per_mode)]
    modes += [ModeSteps(config.rta, per_mode) for config in configs if config.rta != NO_RTA]
    in_training = get_configuration(c.configuration).rta_in_training
    return Work(
        env=c.env,
        algo=c.algo,
        train_filter=c.rta if in_training else NO_RTA,
        steps=steps,
        warmup_steps=warmup,
        updates=tuple(updates),
        evaluation=tuple(modes),
        eval_points=points,
        eval_episodes=(e.episodes, e.final_episodes),
        eval_repeats=repeats,
        episode_steps=episode_steps,
        batched=e.batched,
        vectorised=e.batched and e.vectorised,
        forward=e.forward,
        actions=e.actions,
    )


def _work_mode(work: Work, costs: StepCosts) -> str:
    """`evaluation_mode` of `work`; a sampled mode the calibration has no vector step for
    (PPO's; a calibration older than sampled modes) is priced as deterministic."""
    mode = evaluation_mode(work.forward, work.actions)
    measured = any(
        key.startswith(f"{work.algo}/{work.env}/") and key.endswith(mode_suffix(mode))
        for key in costs.vector_step
    )
    return mode if measured or mode == work.forward else work.forward


def evaluation_calls(work: Work, costs: StepCosts) -> float:
    """Policy calls of all the evaluations of `work`.

    Played one after another, every episode step is one call. Batched, one call serves
    every episode still running, so an evaluation of episodes of equal length takes one
    episode's steps of calls, unless one of its filters is not `memoryless` and does not
    step as arrays (no `vector_step` for it, or `evaluation.vectorised: false`): its
    episodes then play back to back on one env, and that lane sets the evaluation's length.
    """
    if not work.batched:
        return sum(m.steps for m in work.evaluation)
    if work.eval_calls is not None:
        return work.eval_calls
    shared = any(
        f"{work.env}/{m.filter}" in costs.shared_lane
        and not (
            work.vectorised
            and costs.vector(work.algo, work.env, m.filter, _work_mode(work, costs)) is not None
        )
        for m in work.evaluation
    )
    periodic, final = work.eval_episodes if shared else (1, 1)
    again, again_final = work.eval_repeats
    return (work.eval_points * periodic * again + final * again_final) * work.episode_steps


def work_cost(work: Work, costs: StepCosts, group: int = 1) -> Cost:
    """The CPU seconds of `work` at the per-unit `costs`; `group`: the trainings whose
    evaluations are played together with its own (see `evaluation_cost`)."""
    extra = costs.filter(work.env, work.train_filter)
    rollouts = (work.steps - work.warmup_steps) * (costs.rollout(work.algo, work.env) + extra)
    if work.warmup_steps:
        rollouts += work.warmup_steps * (costs.warmup(work.env) + extra)
    updates = sum(u.steps * costs.optimizer(u.kind, u.samples) for u in work.updates)
    return Cost(updates, rollouts, evaluation_cost(work, costs, group), costs.setup_s)


def evaluation_cost(work: Work, costs: StepCosts, group: int = 1) -> float:
    """The CPU seconds of the evaluations of `work`.

    One after another, every episode step costs an evaluation step plus its filter's part.
    Batched, the policy call's fixed part is paid once per lockstep, not per episode step.
    Vectorised, the modes that step as arrays cost their measured `vector_step` per episode
    step (their locksteps' shared part included; a filter with memory that guards it, as
    the ASIFs do, steps as arrays too); the other modes' episodes (a filter with memory,
    one episode at a time) ride along in those locksteps at the per-episode
    part of a step, and pay the shared part alone once the array modes have ended. In a
    group of `group` trainings whose evaluations are played together (SAC seeds trained
    together), the array modes cost `StepCosts.vector_in_group` per episode step.
    """
    step = costs.evaluation(work.algo, work.env)
    if not work.batched:
        return sum(m.steps * (step + costs.filter(work.env, m.filter)) for m in work.evaluation)
    call = costs.call(work.algo, work.env)
    locksteps = evaluation_calls(work, costs)
    mode = _work_mode(work, costs)
    vector = {
        m.filter: costs.vector_in_group(work.algo, work.env, m.filter, mode, group)
        if work.vectorised
        else None
        for m in work.evaluation
    }
    total = 0.0
    for m in work.evaluation:
        per_step = vector[m.filter]
        if per_step is None:
            total += m.steps * (step - call + costs.filter(work.env, m.filter))
        else:
            total += m.steps * per_step
    if any(v is not None for v in vector.values()):
        # The array modes' episodes all run at once: one episode's steps per evaluation.
        again, again_final = work.eval_repeats
        array_locksteps = (work.eval_points * again + again_final) * work.episode_steps
        locksteps = max(locksteps - array_locksteps, 0.0)
    return total + call * locksteps


def makespan(
    durations: Iterable[float], workers: int, after: Sequence[Sequence[int]] | None = None
) -> float:
    """Wall time of jobs started in the given order, each on the first free worker.

    Args:
        durations: each job's duration.
        workers: workers running one job at a time.
        after: per job, the indices of the earlier jobs that must finish before it starts
            (a retraining waits for its parent); a free worker takes the first job whose
            jobs are finished, as the runner does. None: no job waits.
    """
    if workers < 1:
        raise CostModelError(f"workers must be >= 1, got {workers}")
    jobs = list(durations)
    if not after or not any(after):
        free = [0.0] * workers
        end = 0.0
        for duration in jobs:
            start = heapq.heappop(free)
            heapq.heappush(free, start + duration)
            end = max(end, start + duration)
        return end
    ends: dict[int, float] = {}
    left = list(range(len(jobs)))
    free = [0.0] * workers
    while left:
        now = heapq.heappop(free)
        ready = next((j for j in left if all(d in ends and ends[d] <= now for d in after[j])), None)
        if ready is None:
            # Wait for the next job that finishes after `now` (one always runs: the jobs a
            # job waits for come before it).
            heapq.heappush(free, min(e for e in ends.values() if e > now))
            continue
        left.remove(ready)
        ends[ready] = now + jobs[ready]
        heapq.heappush(free, ends[ready])
    return max(ends.values(), default=0.0)


@dataclass(frozen=True)
class Line:
    """One row of an estimate: a set of trainings and what they cost.

    Attributes:
        label: what the row covers.
        trainings: number of trainings.
        steps: environment steps trained.
        cost: CPU seconds by phase.
        wall_s: wall time on the estimate's workers when these trainings run alone.
    """

    label: str
    trainings: int
    steps: int
    cost: Cost
    wall_s: float


@dataclass(frozen=True)
class Estimate:
    """The cost of a planned grid.

    Attributes:
        blocks: one line per grid block (a training counts in the block of its first agent).
        kinds: one line per env and algorithm.
        total: the whole grid.
        remaining: the trainings not finished yet (None when none is finished).
        longest_s: CPU seconds of the longest training (no worker count beats it).
        workers: the worker count the wall times are for.
        assumptions: the assumptions of the estimate.
        other_nets: trainings whose networks differ from the calibrated 64×64 (priced as
            64×64).
        seeds_per_process: the group size priced (`groups`).
        groups: tasks of more than one training (SAC seeds trained together).
    """

    blocks: tuple[Line, ...]
    kinds: tuple[Line, ...]
    total: Line
    remaining: Line | None
    longest_s: float
    workers: int
    assumptions: Assumptions
    other_nets: int = 0
    seeds_per_process: int = 1
    groups: int = 0


def _block_label(index: int, block: GridBlock) -> str:
    return f"block {index} ({','.join(block.env)}; {','.join(block.algo)})"


def _net_archs(config: RunConfig) -> tuple[tuple[int, ...], ...]:
    if config.ppo is not None:
        return (config.ppo.net_arch_pi, config.ppo.net_arch_vf)
    assert config.sac is not None
    return (config.sac.net_arch,)


def _line(
    label: str,
    trainings: Sequence[Training],
    costs: Sequence[Cost],
    workers: int,
    tasks: Sequence[Task] = (),
) -> Line:
    """The line of `trainings`; its wall time runs the tasks (`groups`) that hold them, a
    group as one job (its trainings share one worker)."""
    total = sum(costs, Cost())
    steps = sum(t.agents[0].config.total_timesteps for t in trainings)
    cost_of = {t.training_id: c for t, c in zip(trainings, costs, strict=True)}
    mine = [task for task in (tasks or [(t,) for t in trainings]) if task[0].training_id in cost_of]
    # Trainings of other lines a training waits for count as finished.
    position = {t.training_id: i for i, task in enumerate(mine) for t in task}
    after = [sorted({position[p] for t in task for p in t.after if p in position}) for task in mine]
    durations = [
        sum(cost_of[t.training_id].total_s for t in task if t.training_id in cost_of)
        for task in mine
    ]
    wall = makespan(durations, workers, after)
    return Line(label, len(trainings), steps, total, wall)


def _grouped(work: Work, costs: StepCosts, config: RunConfig, size: int) -> Cost:
    """A training's cost when it trains in a group of `size`: SAC gradient steps stacked,
    evaluations played together."""
    if size <= 1 or config.algo != "sac":
        return work_cost(work, costs)
    cost = work_cost(work, costs, size)
    return Cost(
        cost.updates_s / stacked_speedup(size), cost.rollouts_s, cost.evaluation_s, cost.setup_s
    )


def estimate(
    plan: Plan,
    costs: StepCosts,
    workers: int = 1,
    assumptions: Assumptions | None = None,
    pending: Sequence[Training] | None = None,
    seeds_per_process: int | None = None,
) -> Estimate:
    """The CPU time and wall time of `plan` on `workers` workers.

    Args:
        plan: the grid.
        costs: per-unit CPU costs.
        workers: trainings run in parallel, one per core.
        assumptions: the model's assumptions (default: the upper bounds).
        pending: the trainings still to run; None or all of them gives no `remaining` line.
        seeds_per_process: the group size to price (`groups`); None means the grid's.
    """
    a = assumptions or Assumptions()
    k = plan.spec.seeds_per_process if seeds_per_process is None else seeds_per_process
    tasks = group_tasks(plan.trainings, k)
    size = {t.training_id: len(task) for task in tasks for t in task}
    cost_of = {
        t.training_id: _grouped(
            training_work([g.config for g in t.agents], a),
            costs,
            t.agents[0].config,
            size[t.training_id],
        )
        for t in plan.trainings
    }
    blocks = []
    for i, block in enumerate(plan.spec.blocks):
        chosen = [t for t in plan.trainings if t.agents[0].block == i]
        label = _block_label(i, block)
        blocks.append(
            _line(label, chosen, [cost_of[t.training_id] for t in chosen], workers, tasks)
        )
    groups: dict[tuple[str, str], list[Training]] = {}
    for t in plan.trainings:
        c = t.agents[0].config
        groups.setdefault((c.env, c.algo), []).append(t)
    kinds = tuple(
        _line(f"{env} {algo}", chosen, [cost_of[t.training_id] for t in chosen], workers, tasks)
        for (env, algo), chosen in groups.items()
    )
    every = [cost_of[t.training_id] for t in plan.trainings]
    total = _line("total", plan.trainings, every, workers, tasks)
    remaining = None
    if pending is not None and len(pending) < len(plan.trainings):
        left = group_tasks(pending, k)
        remaining = _line(
            "remaining", pending, [cost_of[t.training_id] for t in pending], workers, left
        )
    other = sum(
        1
        for t in plan.trainings
        if any(arch != CALIBRATED_NET_ARCH for arch in _net_archs(t.agents[0].config))
    )
    longest = max(
        (sum(cost_of[t.training_id].total_s for t in task) for task in tasks), default=0.0
    )
    return Estimate(
        blocks=tuple(blocks),
        kinds=kinds,
        total=total,
        remaining=remaining,
        longest_s=longest,
        workers=workers,
        assumptions=a,
        other_nets=other,
        seeds_per_process=k,
        groups=sum(1 for task in tasks if len(task) > 1),
    )


_UNITS = (("CPU-hours", 3600.0), ("CPU-minutes", 60.0), ("CPU-seconds", 1.0))


def _unit(total_s: float) -> tuple[str, float]:
    """The largest unit in which `total_s` is at least 1 (hours for any real grid)."""
    for name, size in _UNITS:
        if total_s >= size:
            return name, size
    return _UNITS[-1]


def _amount(value: float) -> str:
    """`1,234`, `56.7`, `0.123`; `<0.01` for a sliver and `0` for nothing."""
    if value == 0:
        return "0"
    if value >= 100:
        return f"{value:,.0f}"
    return f"{value:.3g}" if value >= 0.01 else "<0.01"


def duration(seconds: float) -> str:
    """A wall time for people: `45s`, `12m`, `3.4h`, `2.1d`."""
    if seconds < 60:
        return f"{seconds:.0f}s"
    if seconds < 3600:
        return f"{seconds / 60:.0f}m"
    if seconds < 48 * 3600:
        return f"{seconds / 3600:.1f}h"
    return f"{seconds / 86400:.1f}d"


def format_estimate(est: Estimate, source: str) -> str:
    """The estimate as the table `rta-ablate run --dry-run` prints.

    Args:
        est: the estimate.
        source: one line saying where the per-step costs come from.
    """
    unit, size = _unit(est.total.cost.total_s)
    rows = [*est.blocks, *est.kinds, est.total]
    width = min(max(len(line.label) for line in rows), 40)
    wall = f"wall@{est.workers}"
    head = (
        f"{'':{width}} {'trainings':>9} {'steps':>13} {'updates':>8} {'rollouts':>8} "
        f"{'eval':>8} {'total':>8} {wall:>9}"
    )

    def row(line: Line) -> str:
        c = line.cost
        amounts = (c.updates_s, c.rollouts_s, c.evaluation_s, c.total_s)
        return (
            f"{line.label[:width]:{width}} {line.trainings:9d} {line.steps:13,d} "
            + " ".join(f"{_amount(x / size):>8}" for x in amounts)
            + f" {duration(line.wall_s):>9}"
        )

    lines = [f"cost estimate: {unit} by phase, and the wall time on {est.workers} worker(s)"]
    lines += [source, head, *(row(line) for line in rows)]
    if est.remaining is not None:
        lines.append(row(est.remaining))
    t = est.total.cost
    share = max(t.total_s, 1e-12)
    lines.append(
        f"split: updates {t.updates_s / share:.0%}, rollouts {t.rollouts_s / share:.0%}, "
        f"evaluation {t.evaluation_s / share:.0%}; the total includes setup (building models, "
        f"saving runs): {_amount(t.setup_s / size)}"
    )
    lines.append(
        "wall time: one task (a training, or a group of seeds) per worker core, started in "
        "the runner's order,\n  no Ray or start-up overhead; the last tasks to start set the "
        f"tail, and no worker count beats\n  the longest task ({duration(est.longest_s)})"
    )
    a = est.assumptions
    episode = (
        "at full length (max_steps: an upper bound)"
        if a.episode_fraction == 1.0
        else f"at {a.episode_fraction:g} of max_steps"
    )
    epochs = (
        "every PPO actor epoch run (the KL stop ends some early: an upper bound)"
        if a.ppo_epoch_fraction == 1.0
        else f"{a.ppo_epoch_fraction:g} of the PPO actor epochs run before the KL stop"
    )
    lines.append(
        f"assumes: evaluation episodes {episode} (--episode-fraction);\n  {epochs} "
        "(--epoch-fraction)"
    )
    if est.groups:
        lines.append(
            f"seeds per process: up to {est.seeds_per_process}; {est.groups} group(s) of SAC "
            "seeds train together, their gradient steps priced at the measured stacked "
            "speed-up\n  (STACKED_UPDATE_SPEEDUP), their evaluations played together "
            "(vector_group_step, where measured); --seeds-per-process 1 prices every "
            "training alone"
        )
    if est.other_nets:
        lines.append(
            f"note: {est.other_nets} training(s) use networks other than 64x64, priced as 64x64"
        )
    return "\n".join(lines)
