"""Several trainings in one process, stepped in lockstep: the seeds of a cell trained together.

`train_group` trains K trainings (each what one `train_shared` call trains: its runs, its
folders) side by side in one process. Each member keeps everything a training alone has:
its model, env, replay buffer, callbacks (periodic evaluation, checkpoints, progress file),
run folders and random streams. The global random states (Python's, NumPy's, torch's) are
swapped per member around everything it does, so each member draws exactly the numbers it
would draw alone. What the members share is the gradient update of their SAC models: one
`stacked_sac.SeedStack` call updates all of them, which costs about half of K updates on one
core (docs/training.md, "Seeds trained together").

The loop is SB3's `OffPolicyAlgorithm.learn` run for K models at once: each member collects
its rollout (`train_freq` steps) in turn, then all members past `learning_starts` take their
gradient steps together. Members must agree on the schedule (the budget, `train_freq`,
`learning_starts`, the gradient steps and the batch size), which the seeds of one grid cell
do. With `stacked=False`, or models `SeedStack` cannot stack, each member takes its own
gradient steps (`model.train`), in turn; then every member is bitwise the training alone.

Members fail and resume one by one, as trainings alone do: a member whose step fails leaves
the group (its folders handled as `train_shared` handles a failure: kept when they hold a
checkpoint) and the others go on; members resumed from checkpoints at different steps train
in separate lockstep groups, one after the other.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import CallbackList
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

from rta_ablation.training import checkpoint
from rta_ablation.training.algorithms import FAST, FastPaths
from rta_ablation.training.config import RunConfig
from rta_ablation.training.evaluation import evaluate_together
from rta_ablation.training.resolve import ResolvedRun, resolve
from rta_ablation.training.run import (
    Prepared,
    RunResult,
    Session,
    abandon,
    close_session,
    commit,
    open_session,
    prepare,
)
from rta_ablation.training.schema import TrainingConfigError, to_dict

logger = logging.getLogger(__name__)

LOG_INTERVAL = 4
"""Episodes between SB3's log dumps, as `model.learn`'s default."""


@dataclass(frozen=True)
class Member:
    """One training of a group: what one `train_shared` call takes.

    Attributes:
        runs: the runs sharing the training (resolved, or configs resolved here).
        run_dirs: their new folders.
        progress_file: where to keep the training's progress; None writes none.
    """

    runs: Sequence[RunConfig | ResolvedRun]
    run_dirs: Sequence[Path]
    progress_file: Path | None = None


class _Streams:
    """A member's global random states, set while it runs and saved when it stops."""

    def __init__(self) -> None:
        self.states = checkpoint.random_states()

    @contextmanager
    def __call__(self) -> Iterator[None]:
        checkpoint.set_random_states(self.states)
        try:
            yield
        finally:
            self.states = checkpoint.random_states()


@dataclass
class _Live:
    """A member under way."""

    index: int
    prepared: Prepared | None
    streams: _Streams
    session: Session | None = None
    callback: Any = None
    total: int = 0
    start: int = 0
    error: BaseException | None = None
    done: bool = False
    results: list[RunResult] = field(default_factory=list)

    @property
    def done_training(self) -> bool:
        """Whether the member has trained its budget."""
        return bool(self.model.num_timesteps >= self.total)

    @property
    def model(self) -> OffPolicyAlgorithm:
        assert self.session is not None
        model = self.session.training.model
        assert isinstance(model, OffPolicyAlgorithm)
        return model


SCHEDULE_KEYS = ("seed", "rta", "rta_profile", "rta_params", "name")
"""Config keys in which the members of a group may differ (with the runs a training
shares); the rest, the hyperparameters, budget and evaluation schedule among them, must
agree."""


def group_view(config: RunConfig) -> dict[str, Any]:
    """What must agree between the trainings of one group: the config without
    `SCHEDULE_KEYS`."""
    data = dict(to_dict(config))
    for key in SCHEDULE_KEYS:
        data.pop(key, None)
    return data


def _check_group(members: Sequence[Member], resolved: Sequence[Sequence[ResolvedRun]]) -> None:
    views = [group_view(runs[0].config) for runs in resolved]
    for member_runs, view in zip(resolved, views, strict=True):
        if member_runs[0].config.algo != "sac":
            raise TrainingConfigError(
                f"{member_runs[0].config.run_name}: only SAC trainings train in groups "
                "(PPO trains alone)"
            )
        if view != views[0]:
            differing = sorted(
                k for k in view.keys() | views[0].keys() if view.get(k) != views[0].get(k)
            )
            raise TrainingConfigError(
                "the trainings of a group may differ only in their seed and filters: "
                f"{member_runs[0].config.run_name} differs from "
                f"{resolved[0][0].config.run_name} in {differing}"
            )


def train_group(
    members: Sequence[Member],
    preset_file: str = "",
    take_over: bool = False,
    paths: FastPaths = FAST,
    stacked: bool = True,
    shared_evaluation: bool = True,
) -> list[list[RunResult] | BaseException]:
    """Train the members together in this process (see the module's docs).

    Args:
        members: the trainings (SAC, of one grid cell: they differ only in their seed and
            filters).
        preset_file: as `train_shared`'s.
        take_over: as `train_shared`'s (the caller holds every member's lock).
        paths: the fast paths to build the models with.
        stacked: update the members' models as one `SeedStack`; False takes each member's
            own gradient steps (bitwise the trainings alone).
        shared_evaluation: play the periodic evaluations the members reach at the same
            step together, as one vectorised evaluation (`evaluation.evaluate_together`;
            every row is byte-identical to the member's evaluation alone); False plays
            each member's alone.

    Returns:
        Per member, its results or the exception it failed with (its folders are then
        kept when they hold a checkpoint, as `train_shared` keeps them).

    Raises:
        TrainingConfigError: the members cannot train together, before anything is written.
        KeyboardInterrupt: every member is abandoned (resumable from its checkpoint).
    """
    if not members:
        raise TrainingConfigError("a group needs at least one training")
    resolved = [[r if isinstance(r, ResolvedRun) else resolve(r) for r in m.runs] for m in members]
    _check_group(members, resolved)
    t0 = time.perf_counter()
    started = datetime.now(timezone.utc).isoformat()
    lives: list[_Live] = []
    try:
        for i, (member, runs) in enumerate(zip(members, resolved, strict=True)):
            try:
                prepared = prepare(runs, member.run_dirs, take_over)
            except Exception as exc:  # this member fails alone (an interruption propagates)
                lives.append(_Live(i, None, _Streams(), error=exc))
                continue
            live = _Live(i, prepared, _Streams())
            lives.append(live)
            _guard(live, lambda live=live, member=member: _open(live, member, preset_file, paths))
        for step_group in _by_start(lives):
            _learn_together(step_group, stacked, shared_evaluation)
        train_s = (
            time.perf_counter()
            - t0
            - sum(
                live.session.training.periodic.seconds for live in lives if live.session is not None
            )
        )
        steps = sum(
            live.model.num_timesteps - live.start for live in lives if live.session is not None
        )
        finals = _final_together(lives) if shared_evaluation else {}
        for live in lives:
            if live.session is None or live.error is not None:
                continue
            live.session.group = {
                "size": len(members),
                "index": live.index,
                "stacked": stacked,
                "agent_steps_per_s": steps / max(train_s, 1e-9),
                "started": started,
            }
            _guard(live, lambda live=live: _close(live, train_s, finals.get(live.index)))
    except BaseException:
        for live in lives:
            if live.prepared is not None and not live.done:
                abandon(live.prepared)
        raise
    out: list[list[RunResult] | BaseException] = []
    for live in lives:
        if live.error is not None:
            if live.prepared is not None and not live.done:
                abandon(live.prepared)
            out.append(live.error)
        else:
            out.append(live.results)
    return out


def _guard(live: _Live, work: Any) -> None:
    """Run a member's work in its random streams; an exception fails the member alone."""
    if live.error is not None:
        return
    try:
        with live.streams():
            work()
    except Exception as exc:
        logger.error("training of %s failed: %s", _name(live), exc)
        live.error = exc


def _name(live: _Live) -> str:
    if live.prepared is None:
        return f"member {live.index}"
    return ", ".join(d.name for d in live.prepared.run_dirs)


def _open(live: _Live, member: Member, preset_file: str, paths: FastPaths) -> None:
    assert live.prepared is not None
    logger.info("training %s in a group", _name(live))
    live.session = open_session(live.prepared, preset_file, member.progress_file, paths)
    # A fresh model seeded the global generators, a checkpoint restored them: either way
    # they are now this member's.
    live.streams.states = checkpoint.random_states()
    if live.session.training.phase != checkpoint.TRAINING:
        return
    model = live.model
    live.start = int(model.num_timesteps)
    total, reset = live.session.learn_budget()
    live.total, live.callback = model._setup_learn(
        total, CallbackList(live.session.callbacks), reset, "run", False
    )
    live.callback.on_training_start(
        {"self": model, "total_timesteps": live.total, "callback": live.callback}, globals()
    )


def _by_start(lives: Sequence[_Live]) -> list[list[_Live]]:
    """The members that still train, grouped by the step they (re)start from."""
    groups: dict[int, list[_Live]] = {}
    for live in lives:
        if live.error is None and live.session is not None and live.callback is not None:
            groups.setdefault(int(live.model.num_timesteps), []).append(live)
    return [groups[k] for k in sorted(groups)]


def _learn_together(lives: list[_Live], stacked: bool, shared_evaluation: bool) -> None:
    """SB3's `learn` loop for the members, in lockstep; with `shared_evaluation`, the
    periodic evaluations due at a step are played together."""
    from rta_ablation.training.stacked_sac import SeedStack, why_not_stackable

    stacks: dict[tuple[int, ...], SeedStack | None] = {}
    active = [live for live in lives if live.model.num_timesteps < live.total]
    for live in lives:
        if live not in active:
            _guard(live, lambda live=live: live.callback.on_training_end())
    while active:
        if shared_evaluation:
            _evaluate_together(active, final=False)
        trainers: dict[tuple[int, int], list[_Live]] = {}
        for live in list(active):
            wanted: list[int] = []
            _guard(live, lambda live=live, wanted=wanted: wanted.extend(_collect(live)))
            if wanted and live.error is None:
                trainers.setdefault((wanted[0], live.model.batch_size), []).append(live)
        for (steps, batch), group in trainers.items():
            key = tuple(live.index for live in group)
            if stacked and key not in stacks:
                models = [live.model for live in group]
                reason = why_not_stackable(models) if len(group) > 1 else "one member"
                if reason and len(group) > 1:
                    logger.warning(
                        "gradient steps of %d members one by one: %s", len(group), reason
                    )
                stacks[key] = None if reason else SeedStack(models)  # type: ignore[arg-type]
            stack = stacks.get(key) if stacked else None
            if stack is not None:
                _train_stacked(stack, group, steps, batch)
                continue
            for live in group:
                _guard(live, lambda live=live, n=steps, b=batch: live.model.train(n, b))
        ending = [live for live in active if live.error is None and live.done_training]
        active = [live for live in active if live.error is None and not live.done_training]
        if shared_evaluation:
            _evaluate_together(ending, final=True)
        for live in ending:
            _guard(live, lambda live=live: live.callback.on_training_end())


def _final_together(lives: Sequence[_Live]) -> dict[int, Any]:
    """The final evaluations of the members that trained their budget, played together
    (as `_evaluate_together` plays the periodic ones; each member's rows are those of its
    final evaluation alone): per member index, its rows per run. Members of one group that
    did not end at the same step, or with other episode counts, play apart (alone, in
    `close_session`, when a member is the only one of its kind). Its failure fails every
    member it evaluates."""
    kinds: dict[tuple[int, int], list[_Live]] = {}
    for live in lives:
        if live.session is None or live.error is not None:
            continue
        episodes = live.session.configs[0].evaluation.final_episodes
        kinds.setdefault((int(live.model.num_timesteps), episodes), []).append(live)
    out: dict[int, Any] = {}
    for (t, episodes), group in kinds.items():
        found = _played_together(group, "final", t, episodes) if len(group) > 1 else None
        if found is not None:
            out.update({live.index: rows for live, rows in zip(group, found, strict=True)})
    return out


def _played_together(group: Sequence[_Live], phase: str, t: int, episodes: int) -> Any:
    """`evaluate_together` of the members `group` at step `t` (their periodic evaluators,
    which the final evaluation uses too); None when it failed, which fails every member
    of `group`."""
    pairs = [(live.session.training.periodic.evaluator, live.model) for live in group]  # type: ignore[union-attr]
    try:
        return evaluate_together(pairs, phase, t, episodes)
    except Exception as exc:
        logger.error("%s evaluation of %d members together failed: %s", phase, len(group), exc)
        for live in group:
            live.error = exc
        return None


def _evaluate_together(lives: Sequence[_Live], final: bool) -> None:
    """Play the periodic evaluations due now of the members `lives` in one vectorised
    evaluation (`evaluation.evaluate_together`: each member's rows are those of its
    evaluation alone), before their callbacks would play each alone. `final`: at the end
    of their training. Its failure fails every member it evaluates, as a stacked update's
    does."""
    due: dict[tuple[int, int], list[_Live]] = {}
    for live in lives:
        periodic = live.session.training.periodic if live.session is not None else None
        if live.error is None and periodic is not None and periodic.due():
            due.setdefault((int(live.model.num_timesteps), periodic.episodes), []).append(live)
    for (t, episodes), group in due.items():
        if len(group) < 2:
            continue  # its callback evaluates it alone
        found = _played_together(group, "train", t, episodes)
        if found is None:
            continue
        periodics = [live.session.training.periodic for live in group]  # type: ignore[union-attr]
        for live, periodic, per_run in zip(group, periodics, found, strict=True):
            _guard(live, lambda p=periodic, rows=per_run, t=t: p.record(t, rows, final))


def _collect(live: _Live) -> list[int]:
    """One rollout of a member; the gradient steps it then takes ([] for none)."""
    model = live.model
    rollout = model.collect_rollouts(
        model.env,  # type: ignore[arg-type]
        train_freq=model.train_freq,  # type: ignore[arg-type]
        action_noise=model.action_noise,
        callback=live.callback,
        learning_starts=model.learning_starts,
        replay_buffer=model.replay_buffer,  # type: ignore[arg-type]
        log_interval=LOG_INTERVAL,
    )
    if not rollout.continue_training:
        live.total = model.num_timesteps  # stopped by a callback: it ends now
        return []
    if model.num_timesteps > 0 and model.num_timesteps > model.learning_starts:
        steps = model.gradient_steps if model.gradient_steps >= 0 else rollout.episode_timesteps
        if steps > 0:
            return [steps]
    return []


def _train_stacked(stack: Any, group: list[_Live], steps: int, batch: int) -> None:
    """One stacked call; its failure fails every member it updates (their streams have
    drawn the call's samples already)."""

    def draws(k: int) -> Any:
        return group[k].streams()

    try:
        stack.train(steps, batch, draws)
    except Exception as exc:
        logger.error("stacked gradient update failed: %s", exc)
        for live in group:
            live.error = exc


def _close(live: _Live, train_s: float, final: Any = None) -> None:
    assert live.session is not None and live.prepared is not None
    live.results = close_session(live.session, train_s=train_s, final=final)
    commit(live.prepared)
    live.done = True
    live.results = [
        type(r)(d, r.config, r.train_rows, r.final_rows, r.provenance)
        for r, d in zip(live.results, live.prepared.run_dirs, strict=True)
    ]
