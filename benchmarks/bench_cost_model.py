"""The cost model against real, short trainings: predicted and measured time by phase.

One training of each kind (PPO/SAC × pendulum/docking2d × without RTA / with a filter in
training), on the paper grid's settings (preset spinup, task variant act3) cut short: two
PPO rollouts (of 1000 or 2000 steps, the preset's epochs and KL stop), or 500 SAC steps
with real gradient updates from the first rollout on (a warm-up of 125 steps instead of the
preset's 10000), and evaluations of 200-step episodes. Each runs through `train_config`
(the grid runner's own path, run folder included) in this process, one after the other,
with one torch thread.

How the measured split is taken: the model class's `train` (updates) and
`collect_rollouts` (rollouts) and `Evaluator.evaluate` are wrapped with timers; the periodic
evaluations run inside `collect_rollouts` and are taken out of the rollouts. "other" is the
rest of the `train_config` call (building, the learn loop, writing the folder). All in CPU
seconds (`time.process_time`); the wall time of the whole call is printed beside it.

The model's prediction is printed twice: from the config alone (`rta-ablate run --dry-run`'s
figure, with its upper-bound assumptions) and with the counts the run actually had (its
evaluation episodes' lengths, Spinning Up's actor steps after the KL stop), which isolates
the per-step costs from the assumptions.

    python benchmarks/bench_cost_model.py              # calibrate (and cache), then the 8 runs
    python benchmarks/bench_cost_model.py --passes 2   # twice (the figures in docs/grid.md)
    python benchmarks/bench_cost_model.py --cached     # the cached calibration of this host
    python benchmarks/bench_cost_model.py --store src/rta_ablation/data/cost_calibration.json

The calibration is measured afresh by default, right before the runs, so that both see the
same load: on a busy machine CPU time per step grows too (shared cores and caches).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch

from rta_ablation.experiment import calibration
from rta_ablation.experiment.cost import Cost, ModeSteps, UpdateSteps, training_work, work_cost
from rta_ablation.training.algorithms import model_class
from rta_ablation.training.evaluation import Evaluator
from rta_ablation.training.resolve import RunSpec, resolve_config
from rta_ablation.training.run import train_config

FILTERS = {"pendulum": "implicit_simplex", "docking2d": "implicit_asif"}
EVAL = {
    "evaluation.episodes": 2,
    "evaluation.final_episodes": 2,
    "evaluation.at_start": True,
}


def kinds(scale: float) -> list[tuple[str, RunSpec]]:
    """The eight short trainings (budgets times `scale`)."""
    out = []
    for algo in ("ppo", "sac"):
        for env in ("pendulum", "docking2d"):
            if algo == "ppo":
                n_steps = int(1000 * scale) if env == "pendulum" else int(2000 * scale)
                budget = {"total_timesteps": 2 * n_steps, "ppo.n_steps": n_steps}
                every = n_steps
            else:
                steps = int(500 * scale)
                budget = {"total_timesteps": steps, "sac.start_steps": steps // 4}
                every = steps // 2
            overrides: dict[str, Any] = {**budget, **EVAL, "evaluation.every": every}
            if env != "pendulum":
                overrides["task_variant"] = "act3"
                overrides["env_overrides"] = {"max_steps": 200}
            for rta in ("none", FILTERS[env]):
                config = "baseline" if rta == "none" else "rta_no_punishment"
                spec = RunSpec(env, algo, rta, config, 1630, "spinup", overrides=overrides)
                label = f"{algo} {env} {'no RTA' if rta == 'none' else rta}"
                out.append((label, spec))
    return out


@dataclasses.dataclass
class Meter:
    """CPU and wall seconds of one phase."""

    cpu: float = 0.0
    wall: float = 0.0

    def time(self, fn: Callable[..., Any]) -> Callable[..., Any]:
        def timed(*args: Any, **kwargs: Any) -> Any:
            cpu, wall = time.process_time(), time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.cpu += time.process_time() - cpu
                self.wall += time.perf_counter() - wall

        return timed


@dataclasses.dataclass
class Measured:
    """The measured split of one training (CPU seconds) and what it actually did."""

    updates: float
    rollouts: float
    evaluation: float
    other: float
    wall: float
    actor_steps: float | None
    eval_steps: dict[str, float]
    eval_lengths: dict[tuple[str, int, str], list[int]]

    @property
    def total(self) -> float:
        return self.updates + self.rollouts + self.evaluation + self.other


def measure_run(spec: RunSpec, root: Path) -> Measured:
    """Train `spec` into `root` with the phases timed."""
    config, _ = resolve_config(spec)
    updates, rollouts, evaluation, in_rollouts = Meter(), Meter(), Meter(), Meter()
    actor_steps: list[float] = []
    inside = [False]
    # Wrapped on the classes (an instance attribute would be saved with the model).
    cls = model_class(config)
    own = {name: cls.__dict__.get(name) for name in ("train", "collect_rollouts")}
    train, collect, evaluate = cls.train, cls.collect_rollouts, Evaluator.evaluate

    def timed_train(model: Any, *args: Any, **kwargs: Any) -> Any:
        out = updates.time(train)(model, *args, **kwargs)
        steps = model.logger.name_to_value.get("train/actor_steps")
        if steps is not None:
            actor_steps.append(float(steps))
        return out

    def timed_collect(model: Any, *args: Any, **kwargs: Any) -> Any:
        inside[0] = True
        try:
            return rollouts.time(collect)(model, *args, **kwargs)
        finally:
            inside[0] = False

    def timed_evaluate(self: Evaluator, *args: Any, **kwargs: Any) -> Any:
        return (in_rollouts if inside[0] else evaluation).time(evaluate)(self, *args, **kwargs)

    cls.train, cls.collect_rollouts = timed_train, timed_collect  # type: ignore[method-assign]
    Evaluator.evaluate = timed_evaluate  # type: ignore[method-assign]
    cpu, wall = time.process_time(), time.perf_counter()
    try:
        result = train_config(config, root / config.run_name)
    finally:
        for name, value in own.items():
            if value is None:
                delattr(cls, name)
            else:
                setattr(cls, name, value)
        Evaluator.evaluate = evaluate  # type: ignore[method-assign]
    cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
    eval_steps: dict[str, float] = {}
    eval_lengths: dict[tuple[str, int, str], list[int]] = {}
    for row in (*result.train_rows, *result.final_rows):
        key = row.rta if row.eval_rta else "none"
        eval_steps[key] = eval_steps.get(key, 0.0) + row.length
        eval_lengths.setdefault((row.phase, row.timestep, key), []).append(row.length)
    rollout_cpu = rollouts.cpu - in_rollouts.cpu
    eval_cpu = evaluation.cpu + in_rollouts.cpu
    return Measured(
        updates=updates.cpu,
        rollouts=rollout_cpu,
        evaluation=eval_cpu,
        other=cpu - updates.cpu - rollout_cpu - eval_cpu,
        wall=wall,
        actor_steps=sum(actor_steps) if actor_steps else None,
        eval_steps=eval_steps,
        eval_lengths=eval_lengths,
    )


def batched_calls(measured: Measured, env: str, costs: Any) -> float:
    """The policy calls a batched evaluation made for the run's actual episodes: per
    evaluation, its longest lane (an episode, or all episodes of a filter that is not
    memoryless, back to back)."""
    longest: dict[tuple[str, int], int] = {}
    for (phase, timestep, mode), lengths in measured.eval_lengths.items():
        lane = sum(lengths) if f"{env}/{mode}" in costs.shared_lane else max(lengths)
        longest[phase, timestep] = max(longest.get((phase, timestep), 0), lane)
    return float(sum(longest.values()))


def predictions(spec: RunSpec, measured: Measured, costs: Any) -> tuple[Cost, Cost, Any]:
    """The model's cost of `spec` from its config, and with the run's actual counts."""
    config, _ = resolve_config(spec)
    work = training_work([config])
    updates = tuple(
        UpdateSteps(u.kind, measured.actor_steps, u.samples)
        if u.kind == "ppo_spinup_actor" and measured.actor_steps is not None
        else u
        for u in work.updates
    )
    modes = tuple(
        ModeSteps(m.filter, measured.eval_steps.get(m.filter, 0.0)) for m in work.evaluation
    )
    calls = batched_calls(measured, config.env, costs) if work.batched else None
    actual = dataclasses.replace(work, updates=updates, evaluation=modes, eval_calls=calls)
    return work_cost(work, costs), work_cost(actual, costs), work


def _median(values: list[float]) -> float:
    return statistics.median(values)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cached", action="store_true", help="reuse this host's cached costs")
    parser.add_argument("--passes", type=int, default=1, help="calibration + runs, repeated")
    parser.add_argument("--scale", type=float, default=1.0, help="budgets times this")
    parser.add_argument("--store", type=Path, help="also write the last calibration here")
    args = parser.parse_args()
    torch.set_num_threads(1)
    runs = kinds(args.scale)
    results: dict[str, list[tuple[Measured, Cost, Cost, Any]]] = {label: [] for label, _ in runs}
    with tempfile.TemporaryDirectory() as tmp:
        # Untimed: a process's first training pays one-off costs (imports, allocations),
        # once per grid worker.
        measure_run(kinds(0.1)[0][1], Path(tmp) / "warm-up")
        for i in range(args.passes):
            found, fresh = calibration.calibration_for_this_machine(
                recalibrate=not (args.cached and i == 0)
            )
            print(
                f"pass {i + 1}: per-step costs {found.describe()} "
                f"({'measured now' if fresh else 'cached'}; {found.cpu_s:.1f} CPU s, "
                f"wall/CPU {found.load_factor:.2f}, load {found.load_average:.1f} on "
                f"{found.cpus} CPUs)",
                flush=True,
            )
            for label, spec in runs:
                measured = measure_run(spec, Path(tmp) / str(i))
                model, actual, work = predictions(spec, measured, found.costs)
                results[label].append((measured, model, actual, work))
                print(
                    f"  {label}: {measured.total:.1f} CPU s, {measured.wall:.1f} wall s",
                    flush=True,
                )
    if args.store:
        args.store.write_text(json.dumps(calibration.to_json(found), indent=1) + "\n")
        print(f"wrote {args.store}")
    passes = f"median of {args.passes} passes" if args.passes > 1 else "one pass"
    print(f"\n## Split by phase (CPU seconds, {passes}): measured / predicted from the config\n")
    print("| training | steps | updates | rollouts | evaluation | other / setup | total |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for label, passes_ in results.items():
        m = {
            name: _median([getattr(r[0], name) for r in passes_])
            for name in ("updates", "rollouts", "evaluation", "other", "total")
        }
        p = {
            name: _median([getattr(r[1], f"{name}_s") for r in passes_])
            for name in ("updates", "rollouts", "evaluation", "setup", "total")
        }
        print(
            f"| {label} | {passes_[0][3].steps} | {m['updates']:.2f} / {p['updates']:.2f} | "
            f"{m['rollouts']:.2f} / {p['rollouts']:.2f} | "
            f"{m['evaluation']:.2f} / {p['evaluation']:.2f} | {m['other']:.2f} / {p['setup']:.2f} "
            f"| {m['total']:.2f} / {p['total']:.2f} |"
        )
    print(f"\n## Totals ({passes}): predicted / measured\n")
    print(
        "| training | predicted CPU s | measured CPU s | ratio | with actual counts: ratio "
        "| measured wall s | predicted / wall | with actual counts / wall | actor epochs run "
        "| eval episode length |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    summary: dict[str, list[float]] = {"ratio": [], "actual": [], "wall": [], "actual_wall": []}
    for label, passes_ in results.items():
        ratio = _median([r[1].total_s / r[0].total for r in passes_])
        actual = _median([r[2].total_s / r[0].total for r in passes_])
        wall = _median([r[1].total_s / r[0].wall for r in passes_])
        actual_wall = _median([r[2].total_s / r[0].wall for r in passes_])
        for key, value in (
            ("ratio", ratio),
            ("actual", actual),
            ("wall", wall),
            ("actual_wall", actual_wall),
        ):
            summary[key].append(value)
        m, work = passes_[0][0], passes_[0][3]
        planned = sum(u.steps for u in work.updates if u.kind == "ppo_spinup_actor")
        epochs = f"{m.actor_steps / planned:.2f}" if m.actor_steps is not None and planned else "-"
        length = sum(m.eval_steps.values()) / sum(mode.steps for mode in work.evaluation)
        print(
            f"| {label} | {_median([r[1].total_s for r in passes_]):.2f} | "
            f"{_median([r[0].total for r in passes_]):.2f} | {ratio:.2f} | {actual:.2f} | "
            f"{_median([r[0].wall for r in passes_]):.2f} | {wall:.2f} | {actual_wall:.2f} "
            f"| {epochs} | {length:.2f} |"
        )
    for key, text in (
        ("ratio", "predicted/measured CPU"),
        ("actual", "with actual counts"),
        ("wall", "predicted/measured wall"),
        ("actual_wall", "with actual counts / measured wall"),
    ):
        values = summary[key]
        print(f"{text}: median {_median(values):.2f} (range {min(values):.2f}-{max(values):.2f})")
    print(
        "actor epochs run: the share of Spinning Up's actor epochs before the KL stop; eval "
        "episode length: the share of max_steps the evaluation episodes lasted (first pass)"
    )


if __name__ == "__main__":
    main()
