"""SAC with SB3's gradient update and with the lean one, side by side in one process.

Two measurements, each alternating the two variants (SB3's `SAC.train`, and
`lean_sac.LeanSAC`'s) on the same run config (default: Docking2D, `rta_punishment` with the
explicit simplex, task variant act3, seed 0):

1. Per-update cost: two models whose replay buffers were filled with the same
   `--fill` random steps each run `--updates` gradient steps per repeat, in calls of one
   gradient step (preset sb3: `train_freq` 1) and of 50 (preset spinup), batches of 256.
2. End-to-end training throughput of presets sb3 and spinup: a fresh learner per repeat
   trains `--steps` environment steps with its periodic evaluations (every 1000 steps, 10
   episodes with and 10 without the RTA), as a run does; steps/s counts the evaluations'
   time, and the training-only figure leaves it out.

Prints each repeat, then the medians and their ratios. Both variants give the same
parameters (tests/training/test_lean_sac.py); only their speed differs.

    python benchmarks/bench_sac_update.py --updates 300 --steps 3000 --repeats 3
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from typing import Any

import torch as th
from stable_baselines3.common.callbacks import CallbackList
from stable_baselines3.common.logger import Logger

from rta_ablation.training import RunSpec, algorithms
from rta_ablation.training.evaluation import Evaluator, PeriodicEvaluation, RunLabels
from rta_ablation.training.factory import make_plain_env, make_rta_env
from rta_ablation.training.resolve import resolve_config
from rta_ablation.training.run import build_learner

VARIANTS = (("sb3", False), ("lean", True))


def _config(args: argparse.Namespace, preset: str, **overrides: Any) -> Any:
    config, _ = resolve_config(
        RunSpec(
            env=args.env,
            algo="sac",
            rta=args.rta,
            config=args.config,
            seed=0,
            preset=preset,
            overrides={"task_variant": args.task_variant, **overrides},
        )
    )
    return config


def filled_model(config: Any, lean: bool, fill: int) -> Any:
    """A model whose replay buffer holds `fill` random steps (no update yet)."""
    learner = build_learner(config, algorithms.FastPaths(lean_sac_update=lean))
    model = learner.model
    model.learn(fill, callback=learner.rewriter)
    model.set_logger(Logger(None, []))
    return model


def update_ms(model: Any, updates: int, per_call: int, batch_size: int) -> float:
    """Milliseconds per gradient step over `updates` steps in calls of `per_call`."""
    t0 = time.perf_counter()
    for _ in range(updates // per_call):
        model.train(gradient_steps=per_call, batch_size=batch_size)
    return (time.perf_counter() - t0) / (updates // per_call * per_call) * 1e3


def training_rates(config: Any, lean: bool) -> tuple[float, float]:
    """(steps/s with evaluations, steps/s of training alone) of a fresh learner."""
    learner = build_learner(config, algorithms.FastPaths(lean_sac_update=lean))
    evaluator = Evaluator(
        [RunLabels.of(config)],
        [make_rta_env(config)],
        make_plain_env(config),
        config.evaluation.seed_offset,
    )
    periodic = PeriodicEvaluation(
        evaluator,
        every=config.evaluation.every,
        episodes=config.evaluation.episodes,
        total_timesteps=config.total_timesteps,
        at_start=config.evaluation.at_start,
    )
    t0 = time.perf_counter()
    learner.model.learn(config.total_timesteps, callback=CallbackList([learner.rewriter, periodic]))
    seconds = time.perf_counter() - t0
    steps = learner.model.num_timesteps
    return steps / seconds, steps / (seconds - evaluator.seconds)


def _summary(label: str, values: dict[str, list[float]], unit: str, higher: bool) -> str:
    sb3, lean = (statistics.median(values[name]) for name, _ in VARIANTS)
    ratio = lean / sb3 if higher else sb3 / lean
    return f"{label:34s} sb3 {sb3:9.2f}  lean {lean:9.2f} {unit:9s} lean/sb3 speed {ratio:5.2f}x"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="docking2d")
    parser.add_argument("--rta", default="explicit_simplex")
    parser.add_argument("--config", default="rta_punishment")
    parser.add_argument("--task-variant", default="act3")
    parser.add_argument("--fill", type=int, default=2000, help="random steps in the buffer")
    parser.add_argument("--updates", type=int, default=300, help="gradient steps per repeat")
    parser.add_argument("--steps", type=int, default=3000, help="env steps per training")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--skip-updates", action="store_true")
    parser.add_argument("--skip-training", action="store_true")
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    lines = []

    if not args.skip_updates:
        config = _config(
            args, "sb3", **{"total_timesteps": args.fill, "sac.learning_starts": args.fill + 1}
        )
        models = {name: filled_model(config, lean, args.fill) for name, lean in VARIANTS}
        batch = config.sac.batch_size
        for per_call in (1, 50):
            costs: dict[str, list[float]] = {name: [] for name, _ in VARIANTS}
            for repeat in range(args.repeats):
                for name, _ in VARIANTS:
                    ms = update_ms(models[name], args.updates, per_call, batch)
                    costs[name].append(ms)
                    print(f"update, {per_call:2d} per call, repeat {repeat}: {name:4s} {ms:.2f} ms")
            label = f"per update, {per_call} per call, batch {batch}"
            lines.append(_summary(label, costs, "ms", higher=False))

    if not args.skip_training:
        for preset in ("sb3", "spinup"):
            config = _config(args, preset, total_timesteps=args.steps)
            with_eval: dict[str, list[float]] = {name: [] for name, _ in VARIANTS}
            train_only: dict[str, list[float]] = {name: [] for name, _ in VARIANTS}
            for repeat in range(args.repeats):
                for name, lean in VARIANTS:
                    rate, bare = training_rates(config, lean)
                    with_eval[name].append(rate)
                    train_only[name].append(bare)
                    print(
                        f"training {preset}, repeat {repeat}: {name:4s} {rate:6.1f} steps/s "
                        f"with evaluations, {bare:6.1f} without",
                        flush=True,
                    )
            lines.append(
                _summary(f"{preset}: steps/s with evaluations", with_eval, "steps/s", True)
            )
            lines.append(_summary(f"{preset}: steps/s training alone", train_only, "steps/s", True))

    print(
        f"\nmedians of {args.repeats} interleaved repeats ({args.env}, {args.config}, "
        f"{args.rta}, {args.task_variant}; {args.steps} steps per training):"
    )
    for line in lines:
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
