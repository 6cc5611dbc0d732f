"""Per-unit CPU costs of this machine for the cost model: a short measurement, cached.

`measure` times real work with the package's own training stack (short, in this process,
one torch thread): rollouts and evaluation episodes of each algorithm on each env, every
filter's share of an env step, PPO and SAC optimizer steps at two batch sizes. All figures
are CPU time (`time.process_time`), so a busy machine inflates them less than wall time;
the measurement's wall/CPU ratio is kept as its `load_factor`.

The result is cached as JSON in `cost_calibration.json` under `$RTA_ABLATION_CACHE`, else
`$XDG_CACHE_HOME/rta-ablation` (default `~/.cache/rta-ablation`), one entry per host,
package version and torch thread count. The package ships the figures of one machine
(`rta_ablation/data/cost_calibration.json`) for `--no-calibrate`.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import logging
import os
import socket
import statistics
import tempfile
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from datetime import datetime, timezone
from importlib import resources
from pathlib import Path
from typing import Any

from rta_ablation import __version__
from rta_ablation.experiment.cost import (
    GROUP_EVAL,
    UPDATE_KINDS,
    CostModelError,
    LinearCost,
    StepCosts,
    evaluation_mode,
    mode_suffix,
)
from rta_ablation.rows import ACTION_MODES, DETERMINISTIC_ACTIONS
from rta_ablation.training.config import FORWARD_MODES
from rta_ablation.training.fast_paths import FAST, FastPaths

logger = logging.getLogger(__name__)

CACHE_FILE = "cost_calibration.json"
CACHE_ENV_VAR = "RTA_ABLATION_CACHE"
"""Environment variable naming the folder of the calibration cache."""
TORCH_THREADS = 1
"""Torch threads of the measurement: a grid worker's (one training per core)."""
MEASURE_CPU_S = 180.0
"""About what `measure` takes on a 2-core VM (CPU seconds)."""
_FORMAT = 3


@dataclass(frozen=True)
class Calibration:
    """Per-unit costs and where and when they were measured.

    Attributes:
        costs: the per-unit CPU costs.
        host: host name of the machine.
        measured: when (UTC, ISO 8601).
        version: rta-ablation version that measured them.
        torch_threads: torch intra-op threads during the measurement.
        load_factor: wall time / CPU time of the measurement (1 on an idle core; more on a
            busy machine).
        cpu_s: CPU seconds the measurement took.
        load_average: the machine's 1-minute load average when the measurement ended.
        cpus: the machine's CPU count.
    """

    costs: StepCosts
    host: str
    measured: str
    version: str
    torch_threads: int
    load_factor: float
    cpu_s: float
    load_average: float
    cpus: int

    @property
    def key(self) -> str:
        """The cache key: host, package version and torch threads."""
        return cache_key(self.host, self.version, self.torch_threads)

    def describe(self) -> str:
        """`host 'vm', 2026-12-16 17:05 UTC` for messages."""
        when = self.measured[:16].replace("T", " ")
        return f"host {self.host!r}, {when} UTC"

    @property
    def busy(self) -> bool:
        """The machine was busy during the measurement: besides the measurement itself, more
        runnable processes than CPUs (load average at least CPUs + 1), or its wall time well
        above its CPU time. CPU time per step grows on a busy machine too (shared cores and
        caches), so its figures overstate an idle machine's."""
        return self.load_average >= self.cpus + 1 or self.load_factor >= 1.3


def cache_key(host: str, version: str, torch_threads: int) -> str:
    """The key of a calibration in the cache file."""
    return f"{host}|rta-ablation {version}|torch threads {torch_threads}"


def cache_path() -> Path:
    """The cache file: in `$RTA_ABLATION_CACHE`, else `$XDG_CACHE_HOME/rta-ablation`, else
    `~/.cache/rta-ablation`."""
    folder = os.environ.get(CACHE_ENV_VAR)
    if folder:
        return Path(folder) / CACHE_FILE
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "rta-ablation" / CACHE_FILE


def stored_path() -> Path:
    """The figures shipped in the package (`rta_ablation/data/cost_calibration.json`)."""
    return Path(str(resources.files("rta_ablation").joinpath("data").joinpath(CACHE_FILE)))


def to_json(calibration: Calibration) -> dict[str, Any]:
    """Plain data of a calibration (as the cache and the shipped file hold it)."""
    data = dataclasses.asdict(calibration)
    data["costs"]["shared_lane"] = sorted(calibration.costs.shared_lane)
    return data


def from_json(data: Any, where: str) -> Calibration:
    """A calibration from its plain data.

    Raises:
        CostModelError: missing or malformed fields (naming `where`).
    """
    try:
        c = data["costs"]
        costs = StepCosts(
            rollout_step=_floats(c["rollout_step"]),
            warmup_step=_floats(c["warmup_step"]),
            eval_step=_floats(c["eval_step"]),
            filter_step=_floats(c["filter_step"]),
            update={
                kind: LinearCost(
                    float(c["update"][kind]["fixed_s"]), float(c["update"][kind]["per_sample_s"])
                )
                for kind in UPDATE_KINDS
            },
            setup_s=float(c["setup_s"]),
            eval_call=_floats(c["eval_call"]),
            shared_lane=frozenset(str(key) for key in c["shared_lane"]),
            vector_step=_floats(c.get("vector_step", {})),
            vector_group_step=_floats(c.get("vector_group_step", {})),
        )
        return Calibration(
            costs=costs,
            host=str(data["host"]),
            measured=str(data["measured"]),
            version=str(data["version"]),
            torch_threads=int(data["torch_threads"]),
            load_factor=float(data["load_factor"]),
            cpu_s=float(data["cpu_s"]),
            load_average=float(data["load_average"]),
            cpus=int(data["cpus"]),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise CostModelError(
            f"{where}: not a cost calibration ({type(exc).__name__}: {exc})"
        ) from None


def _floats(table: Mapping[str, Any]) -> dict[str, float]:
    return {str(k): float(v) for k, v in table.items()}


def stored_calibration() -> Calibration:
    """The figures shipped in the package (used with `--no-calibrate`)."""
    path = stored_path()
    return from_json(json.loads(path.read_text(encoding="utf-8")), str(path))


def _read_cache(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return {}
    except (OSError, ValueError) as exc:
        logger.warning("ignoring unreadable cost calibration cache %s: %s", path, exc)
        return {}
    if not isinstance(data, dict) or data.get("format") != _FORMAT:
        return {}
    entries = data.get("calibrations")
    return entries if isinstance(entries, dict) else {}


def cached_calibration(key: str, path: Path | None = None) -> Calibration | None:
    """The cached calibration of `key`, or None (absent or unreadable)."""
    path = path or cache_path()
    entry = _read_cache(path).get(key)
    if entry is None:
        return None
    try:
        return from_json(entry, str(path))
    except CostModelError as exc:
        logger.warning("ignoring a malformed cost calibration: %s", exc)
        return None


def save_calibration(calibration: Calibration, path: Path | None = None) -> Path:
    """Add `calibration` to the cache file (other hosts' entries are kept), atomically."""
    path = path or cache_path()
    entries = _read_cache(path)
    entries[calibration.key] = to_json(calibration)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    text = json.dumps({"format": _FORMAT, "calibrations": entries}, indent=1, sort_keys=True)
    tmp.write_text(text + "\n", encoding="utf-8")
    os.replace(tmp, path)
    return path


def calibration_for_this_machine(
    recalibrate: bool = False,
    path: Path | None = None,
    measure_fn: Callable[[], StepCosts] | None = None,
    host: str | None = None,
    notify: Callable[[str], None] | None = None,
) -> tuple[Calibration, bool]:
    """The cached calibration of this host, measured now if absent (or `recalibrate`).

    Args:
        recalibrate: measure even if a cached calibration exists.
        path: the cache file; None means `cache_path()`.
        measure_fn: the measurement (default `measure`).
        host: the host name; None means this one's.
        notify: called with one line before a measurement starts.

    Returns:
        The calibration, and whether it was measured now.
    """
    path = path or cache_path()
    host = host or socket.gethostname()
    key = cache_key(host, __version__, TORCH_THREADS)
    if not recalibrate:
        found = cached_calibration(key, path)
        if found is not None:
            return found, False
    if notify is not None:
        notify(
            f"calibrating the cost model on this machine (about {MEASURE_CPU_S:.0f} CPU seconds, "
            f"once per host; cached in {path})"
        )
    wall0, cpu0 = time.perf_counter(), time.process_time()
    costs = (measure_fn or measure)()
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    calibration = Calibration(
        costs=costs,
        host=host,
        measured=datetime.now(timezone.utc).isoformat(timespec="seconds"),
        version=__version__,
        torch_threads=TORCH_THREADS,
        load_factor=wall / max(cpu, 1e-9),
        cpu_s=cpu,
        load_average=os.getloadavg()[0],
        cpus=os.cpu_count() or 1,
    )
    try:
        save_calibration(calibration, path)
    except OSError as exc:
        logger.warning("could not cache the cost calibration in %s: %s", path, exc)
    return calibration, True


# --- the measurement ---------------------------------------------------------------------

ROUNDS = 3
"""Every unit is timed once per round, all units in turn, and the median over the rounds
counts: the load of a busy machine drifts, and a filter's cost is a small difference of two
larger times taken side by side."""
PPO_CHUNK = 200
"""PPO training steps per round, per env."""
FILTER_CHUNK = 100
"""PPO training steps per round, per env and filter."""
SAC_CHUNK = 150
"""SAC training steps and warm-up steps per round, per env (rollouts of `SAC_TRAIN_FREQ`)."""
SAC_TRAIN_FREQ = 50
"""Steps per SAC rollout, as in the spinup presets (the per-step share of SB3's rollout
overhead depends on it)."""
EPISODE_STEPS = 200
"""`max_steps` of the timed envs: one evaluation episode per round, per algorithm and env."""
PPO_SAMPLES = (512, 8192)
"""Full-batch sizes at which PPO's optimizer steps are timed (two points of a line)."""
PPO_EPOCHS = 4
"""PPO epochs per timed update."""
SAC_BATCHES = (64, 256)
"""Batch sizes at which SAC's gradient steps are timed."""
SAC_GRADIENT_STEPS = 16
"""SAC gradient steps per round and batch size."""
EVAL_BATCH = 8
"""Episodes of the timed batched evaluation (beside one episode alone)."""

Sample = Callable[[], float]
"""Times one unit once: CPU seconds per step (or per optimizer step)."""


def _cpu(fn: Callable[[], object]) -> float:
    start = time.process_time()
    fn()
    return time.process_time() - start


def _config(env: str, algo: str, rta: str, overrides: Mapping[str, Any]) -> Any:
    from rta_ablation.training.resolve import RunSpec, resolve_config

    config, _ = resolve_config(
        RunSpec(
            env=env,
            algo=algo,
            rta=rta,
            config="baseline" if rta == "none" else "rta_no_punishment",
            seed=0,
            preset="sb3",
            overrides={"env_overrides": {"max_steps": EPISODE_STEPS}, **overrides},
        )
    )
    return config


def _ppo_overrides(style: str, n_steps: int, epochs: int) -> dict[str, Any]:
    return {
        "ppo.style": style,
        "ppo.n_steps": n_steps,
        "ppo.n_epochs": epochs,
        "ppo.batch_size": None,
        "ppo.target_kl": None,
        "ppo.max_grad_norm": None if style == "spinup" else 0.5,
    }


def _linear(a: tuple[int, float], b: tuple[int, float]) -> LinearCost:
    """The line through two (samples, seconds) points, clipped to non-negative terms."""
    (n1, t1), (n2, t2) = a, b
    slope = max((t2 - t1) / (n2 - n1), 0.0)
    return LinearCost(max(t1 - slope * n1, 0.0), slope)


def _rollout(learner: Any, steps: int, env_s: list[float] | None = None) -> Sample:
    """Per training step: `learn` for `steps` more steps, less its optimizer steps.

    Args:
        learner: a run's learner.
        steps: steps per sample.
        env_s: if given, receives per sample the CPU seconds per step spent inside the
            training env's `step` (the env, and the RTA wrapper of a filtered env).
    """
    model, env = learner.model, learner.train_env
    train, step = model.train, env.step
    spent = [0.0, 0.0]  # optimizer, env steps

    def timed_train(*args: Any, **kwargs: Any) -> None:
        start = time.process_time()
        train(*args, **kwargs)
        spent[0] += time.process_time() - start

    def timed_step(action: Any) -> Any:
        start = time.process_time()
        out = step(action)
        spent[1] += time.process_time() - start
        return out

    model.train = timed_train
    if env_s is not None:
        env.step = timed_step

    def sample() -> float:
        spent[:] = [0.0, 0.0]
        before = model.num_timesteps
        cpu = _cpu(lambda: model.learn(steps, callback=learner.rewriter, reset_num_timesteps=False))
        done = model.num_timesteps - before  # whole rollouts: may pass `steps`
        if env_s is not None:
            env_s.append(spent[1] / done)
        return (cpu - spent[0]) / done

    return sample


def _evaluation(learner: Any) -> Sample:
    """Per step of one evaluation episode without RTA (the `Evaluator` of a run)."""
    from rta_ablation.training.evaluation import Evaluator
    from rta_ablation.training.factory import NO_RTA

    config = dataclasses.replace(
        learner.config,
        rta=NO_RTA,
        evaluation=dataclasses.replace(learner.config.evaluation, vectorised=False),
    )
    evaluator = Evaluator.for_runs([config])

    def sample() -> float:
        rows: list[Any] = []
        cpu = _cpu(lambda: rows.extend(evaluator.evaluate(learner.model, "train", 0, 1)[0]))
        return cpu / sum(row.length for row in rows)

    return sample


def _vector_config(
    learner: Any, filter_name: str, forward: str, actions: str = DETERMINISTIC_ACTIONS
) -> Any:
    """The learner's run under `filter_name`, evaluated vectorised with `forward` and
    `actions`."""
    return dataclasses.replace(
        learner.config,
        rta=filter_name,
        evaluation=dataclasses.replace(
            learner.config.evaluation,
            batched=True,
            vectorised=True,
            forward=forward,
            actions=actions,
        ),
    )


def _per_episode_step(play: Callable[[], list[Any]]) -> Sample:
    """CPU seconds per episode step of the rows `play` returns, timed once per call."""

    def sample() -> float:
        rows: list[Any] = []
        cpu = _cpu(lambda: rows.extend(play()))
        return cpu / sum(row.length for row in rows)

    return sample


def _vector_evaluation(
    learner: Any,
    filter_name: str,
    forward: str = "per_row",
    actions: str = DETERMINISTIC_ACTIONS,
) -> Sample | None:
    """Per episode step of a vectorised evaluation of `EVAL_BATCH` episodes under
    `filter_name` (`none`: without RTA) with the policy's `forward` mode and `actions`, or
    None where that mode does not step as arrays."""
    from rta_ablation.training.evaluation import Evaluator
    from rta_ablation.training.factory import NO_RTA

    config = _vector_config(learner, filter_name, forward, actions)
    evaluator = Evaluator.for_runs([config])
    plain = filter_name == NO_RTA

    def play() -> list[Any]:
        return evaluator.evaluate(learner.model, "train", 0, EVAL_BATCH, without_rta=plain)[0]

    play()
    plans = list(evaluator._vector.values())
    if not plans or any(plan is None or plan.scalar for plan in plans):
        return None

    return _per_episode_step(play)


def _vector_group_evaluation(
    learner: Any, filter_name: str, forward: str, actions: str = DETERMINISTIC_ACTIONS
) -> Sample | None:
    """Per episode step of `GROUP_EVAL` trainings' vectorised evaluations played together
    (`evaluation.evaluate_together`, as a group of seeds plays them), each of `EVAL_BATCH`
    episodes under `filter_name` as in `_vector_evaluation`, or None where that mode does
    not step as arrays together. The trainings share the learner's model; their runs are
    labelled with seeds of their own, as a group's are."""
    from rta_ablation.training.evaluation import Evaluator, evaluate_together
    from rta_ablation.training.factory import NO_RTA

    config = _vector_config(learner, filter_name, forward, actions)
    pairs = [
        (Evaluator.for_runs([dataclasses.replace(config, seed=config.seed + k)]), learner.model)
        for k in range(GROUP_EVAL)
    ]
    plain = filter_name == NO_RTA

    def play() -> list[Any]:
        found = evaluate_together(pairs, "train", 0, EVAL_BATCH, without_rta=plain)
        return [row for per_run in found for row in per_run[0]]

    play()
    if not any(key[0] == "together" and plan for key, plan in pairs[0][0]._vector.items()):
        return None

    return _per_episode_step(play)


def _evaluation_call(learner: Any) -> Sample:
    """The fixed part of one batched evaluation lockstep without RTA: one episode alone and
    `EVAL_BATCH` episodes side by side, timed in turn. With c(T, S) = a·T + b·S for T
    locksteps and S episode steps, the single episode gives a + b and the batch a."""
    from rta_ablation.training.evaluation import Evaluator
    from rta_ablation.training.factory import NO_RTA

    config = dataclasses.replace(
        learner.config,
        rta=NO_RTA,
        evaluation=dataclasses.replace(learner.config.evaluation, batched=True, vectorised=False),
    )
    evaluator = Evaluator.for_runs([config])

    def timed(episodes: int) -> tuple[float, list[int]]:
        rows: list[Any] = []
        cpu = _cpu(lambda: rows.extend(evaluator.evaluate(learner.model, "train", 0, episodes)[0]))
        return cpu, [row.length for row in rows]

    def sample() -> float:
        one, (length,) = timed(1)
        per_step = one / length
        many, lengths = timed(EVAL_BATCH)
        played, locksteps = sum(lengths), max(lengths)
        if played == locksteps:  # one episode lasted: nothing shared to tell apart
            return 0.0
        call = (per_step * played - many) / (played - locksteps)
        return min(max(call, 0.0), per_step)

    return sample


def _fill_rollout_buffer(model: Any) -> None:
    """Fill a PPO model's rollout buffer with random transitions (through the buffer's own
    `add`): an optimizer step costs the same whatever the data, and this is far cheaper
    than collecting a long rollout."""
    import numpy as np
    import torch
    from stable_baselines3.common.logger import Logger

    model.set_logger(Logger(None, []))  # `train` records its losses
    buffer = model.rollout_buffer
    n = buffer.buffer_size
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(n, 1, *model.observation_space.shape)).astype(np.float32)
    actions = rng.uniform(-1.0, 1.0, size=(n, 1, *model.action_space.shape)).astype(np.float32)
    with torch.no_grad():
        values, log_prob, _ = model.policy.evaluate_actions(
            torch.as_tensor(obs[:, 0]), torch.as_tensor(actions[:, 0])
        )
    rewards = rng.normal(size=(n, 1)).astype(np.float32)
    starts = np.zeros((n, 1), dtype=np.float32)
    buffer.reset()
    for i in range(n):
        step = slice(i, i + 1)
        buffer.add(obs[i], actions[i], rewards[i], starts[i], values[step], log_prob[step])
    buffer.compute_returns_and_advantage(values[-1:], np.zeros(1, dtype=bool))


def _ppo_update(model: Any, critic_only: bool) -> Sample:
    """Per epoch of one full-batch PPO update; `critic_only`: Spinning Up's critic epochs
    alone (a KL stop before the first actor step)."""

    def sample() -> float:
        model.target_kl = -1.0 if critic_only else None
        return _cpu(model.train) / PPO_EPOCHS

    return sample


def _sac_update(model: Any, batch: int) -> Sample:
    """Per SAC gradient step on batches of `batch` transitions."""
    return lambda: (
        _cpu(lambda: model.train(SAC_GRADIENT_STEPS, batch_size=batch)) / (SAC_GRADIENT_STEPS)
    )


def measure(progress: Callable[[str], None] | None = None, paths: FastPaths = FAST) -> StepCosts:
    """Time every unit of the cost model on this machine (about `MEASURE_CPU_S`).

    A filter's cost is what its RTA wrapper adds to the env steps of a PPO training rollout
    (timed inside the env's `step`, so the policy's time does not blur the difference), on
    an untrained policy's near-random actions: the docking filters then intervene on about
    10–40 % of the steps, about as often as in the evaluations of finished paper-budget
    runs (a filter's cost depends on how often it has to act). It is used for training and
    evaluation steps alike.

    Args:
        progress: called with a short note before each part.
        paths: the fast paths the trainings are built with (`FastPaths`; by default every
            one on, as runs use).
    """
    import torch

    from rta_ablation.envs.registration import ENV_IDS
    from rta_ablation.rta import available_filters
    from rta_ablation.training.evaluation import env_memoryless
    from rta_ablation.training.factory import make_rta_env
    from rta_ablation.training.run import build_learner
    from rta_ablation.training.schema import TrainingConfigError

    note = progress or (lambda text: logger.debug("calibrating: %s", text))
    torch.set_num_threads(TORCH_THREADS)
    envs = tuple(ENV_IDS)
    builds: list[float] = []
    filter_builds: list[float] = []
    shared_lane: set[str] = set()

    def build(config: Any) -> Any:
        learners: list[Any] = []
        builds.append(_cpu(lambda: learners.append(build_learner(config, paths))))
        return learners[0]

    note("building the models")
    # Untimed: the first steps of a process pay one-off costs (lazy imports, allocations).
    warm = build(_config(envs[0], "ppo", "none", _ppo_overrides("sb3", 64, 1)))
    warm.model.learn(64, callback=warm.rewriter)
    builds.clear()
    units: dict[str, Sample] = {}
    env_s: dict[str, list[float]] = {}
    for env_name in envs:
        overrides = _ppo_overrides("spinup", FILTER_CHUNK, 1)
        defined = []
        for name in ("none", *available_filters()):
            try:
                config = _config(env_name, "ppo", name, overrides)
            except TrainingConfigError:
                continue  # the filter is not defined for this env
            defined.append(name)
            if name != "none":
                start = time.process_time()
                rta_env = make_rta_env(config)
                filter_builds.append(time.process_time() - start)
                if not env_memoryless(rta_env):
                    shared_lane.add(f"{env_name}/{name}")
            key = f"{env_name}/{name}"
            env_s[key] = []
            units[f"filter/{key}"] = _rollout(build(config), FILTER_CHUNK, env_s[key])
        plain_config = _config(env_name, "ppo", "none", _ppo_overrides("spinup", PPO_CHUNK, 1))
        plain = build(plain_config)
        units[f"ppo/{env_name}/none"] = _rollout(plain, PPO_CHUNK)
        units[f"eval/ppo/{env_name}"] = _evaluation(plain)
        units[f"call/ppo/{env_name}"] = _evaluation_call(plain)
        no_training = {"sac.learning_starts": 10**9, "sac.train_freq": SAC_TRAIN_FREQ}
        random = build(_config(env_name, "sac", "none", {**no_training, "sac.start_steps": 10**9}))
        policy = build(_config(env_name, "sac", "none", {**no_training, "sac.start_steps": 0}))
        units[f"warmup/{env_name}"] = _rollout(random, SAC_CHUNK)
        units[f"sac/{env_name}/none"] = _rollout(policy, SAC_CHUNK)
        units[f"eval/sac/{env_name}"] = _evaluation(policy)
        units[f"call/sac/{env_name}"] = _evaluation_call(policy)
        for algo, learner in (("ppo", plain), ("sac", policy)):
            for name in defined:
                # Sampled actions for SAC, whose grid block evaluates with them.
                readings = ACTION_MODES if algo == "sac" else (DETERMINISTIC_ACTIONS,)
                for forward, actions in itertools.product(FORWARD_MODES, readings):
                    suffix = mode_suffix(evaluation_mode(forward, actions))
                    vector = _vector_evaluation(learner, name, forward, actions)
                    if vector is not None:
                        units[f"vector/{algo}/{env_name}/{name}{suffix}"] = vector
                    if vector is None or algo != "sac":
                        continue  # groups are SAC's, priced beside the step alone
                    together = _vector_group_evaluation(learner, name, forward, actions)
                    if together is not None:
                        units[f"group/{algo}/{env_name}/{name}{suffix}"] = together
        if env_name == envs[0]:
            for batch in SAC_BATCHES:  # after the rollouts: the replay buffer holds data
                units[f"update/sac/{batch}"] = _sac_update(policy.model, batch)
            with tempfile.TemporaryDirectory() as tmp:
                start = time.process_time()
                policy.model.save(Path(tmp) / "model.zip")
                save = time.process_time() - start
    for style in ("sb3", "spinup"):
        for n in PPO_SAMPLES:
            model = build(_config(envs[0], "ppo", "none", _ppo_overrides(style, n, PPO_EPOCHS)))
            _fill_rollout_buffer(model.model)
            units[f"update/{style}/{n}"] = _ppo_update(model.model, False)
            if style == "spinup":
                units[f"update/critic/{n}"] = _ppo_update(model.model, True)
    samples: dict[str, list[float]] = {key: [] for key in units}
    for i in range(ROUNDS):
        note(f"timing round {i + 1}/{ROUNDS}")
        for key, sample in units.items():
            samples[key].append(sample())

    def median(key: str) -> float:
        return statistics.median(samples[key])

    def difference(key: str, base: str) -> float:
        pairs = zip(samples[key], samples[base], strict=True)
        return max(statistics.median(a - b for a, b in pairs), 0.0)

    filters = {}
    for key, times in env_s.items():
        env_name, _, name = key.partition("/")
        if name != "none":
            pairs = zip(times, env_s[f"{env_name}/none"], strict=True)
            filters[key] = max(statistics.median(a - b for a, b in pairs), 0.0)
    sizes = PPO_SAMPLES
    update = {
        "ppo_sb3": _linear(*((n, median(f"update/sb3/{n}")) for n in sizes)),
        "ppo_spinup_actor": _linear(
            *((n, difference(f"update/spinup/{n}", f"update/critic/{n}")) for n in sizes)
        ),
        "ppo_spinup_critic": _linear(*((n, median(f"update/critic/{n}")) for n in sizes)),
        "sac": _linear(*((b, median(f"update/sac/{b}")) for b in SAC_BATCHES)),
    }
    return StepCosts(
        rollout_step={f"{a}/{e}": median(f"{a}/{e}/none") for a in ("ppo", "sac") for e in envs},
        warmup_step={e: median(f"warmup/{e}") for e in envs},
        eval_step={f"{a}/{e}": median(f"eval/{a}/{e}") for a in ("ppo", "sac") for e in envs},
        filter_step=filters,
        update=update,
        setup_s=statistics.median(builds) + statistics.median(filter_builds) + save,
        eval_call={f"{a}/{e}": median(f"call/{a}/{e}") for a in ("ppo", "sac") for e in envs},
        shared_lane=frozenset(shared_lane),
        vector_step={
            key.removeprefix("vector/"): median(key) for key in units if key.startswith("vector/")
        },
        vector_group_step={
            key.removeprefix("group/"): median(key) for key in units if key.startswith("group/")
        },
    )
