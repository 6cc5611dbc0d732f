"""Rollout throughput of PPO with SB3's policy forward pass and with the lean one, side by side.

Both variants run in this process, alternating, on the same run config (default: Docking2D,
preset spinup, `rta_punishment` with the explicit simplex, task variant act3): each repeat
builds a fresh learner and times one rollout of `--steps` environment steps (policy forward,
filter, env, buffer). Prints each repeat, the medians and their ratio. The rollouts of the
two variants are bitwise the same (tests/training/test_run.py); only their speed differs.

    python benchmarks/bench_ppo_rollout.py --steps 4096 --repeats 5
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import torch as th

from rta_ablation.training import RunSpec, algorithms
from rta_ablation.training.resolve import resolve_config
from rta_ablation.training.run import build_learner


def rollout_seconds(config: object, steps: int, lean: bool) -> float:
    """Wall seconds of one rollout of `steps` steps from a fresh learner."""
    learner = build_learner(config, algorithms.FastPaths(lean_forward=lean))  # type: ignore[arg-type]
    model = learner.model
    model.n_steps = steps
    model.rollout_buffer.buffer_size = steps
    model.rollout_buffer.reset()
    _, callback = model._setup_learn(steps, callback=learner.rewriter)
    callback.on_training_start(locals(), globals())
    t0 = time.perf_counter()
    model.collect_rollouts(model.env, callback, model.rollout_buffer, n_rollout_steps=steps)
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="docking2d")
    parser.add_argument("--rta", default="explicit_simplex")
    parser.add_argument("--config", default="rta_punishment")
    parser.add_argument("--preset", default="spinup")
    parser.add_argument("--task-variant", default="act3")
    parser.add_argument("--steps", type=int, default=4096, help="steps per rollout")
    parser.add_argument("--repeats", type=int, default=5, help="rollouts per variant")
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    config, _ = resolve_config(
        RunSpec(
            env=args.env,
            algo="ppo",
            rta=args.rta,
            config=args.config,
            seed=0,
            preset=args.preset,
            overrides={"task_variant": args.task_variant},
        )
    )
    rates: dict[str, list[float]] = {"sb3": [], "lean": []}
    for repeat in range(args.repeats):
        for name, lean in (("sb3", False), ("lean", True)):
            seconds = rollout_seconds(config, args.steps, lean)
            rates[name].append(args.steps / seconds)
            print(f"repeat {repeat}: {name:4s} {args.steps / seconds:7.0f} steps/s", flush=True)
    sb3, lean = (statistics.median(rates[k]) for k in ("sb3", "lean"))
    print(
        f"median rollout steps/s: sb3 forward {sb3:.0f}, lean forward {lean:.0f}; "
        f"ratio {lean / sb3:.2f} ({args.env}, {args.preset}, {args.config}, {args.rta}, "
        f"{args.steps} steps x {args.repeats})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
