"""Where a PPO docking training step goes: policy forward pass, filter, plant, the rest, update.

For each RTA (default: none, explicit simplex, implicit ASIF) a fresh learner of the run
config (default: Docking2D, `rta_punishment`, preset sb3, task variant act3, the lean
forward pass) collects `--steps` rollout steps with timers around the policy's forward
pass, the filter's `filter`/`backup` calls and the plant's own `step`; "rest" is the rollout
time left (SB3's buffer and tensor conversions, the wrappers, the configuration's callback).
Then one `train()` call on that rollout is timed. Prints microseconds per rollout step by
part, and the update's seconds per rollout step. A filter-free configuration (`baseline`)
is used for `none`. Single-env semantics throughout (`n_envs = 1`, as in the paper).

    python benchmarks/bench_ppo_breakdown.py --steps 4096
    python benchmarks/bench_ppo_breakdown.py --steps 10564 --no-kl-stop  # one whole rollout
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from typing import Any

import torch as th

from rta_ablation.rta import RTAWrapper
from rta_ablation.training import RunSpec
from rta_ablation.training.resolve import resolve_config
from rta_ablation.training.run import build_learner

PARTS = ("forward", "filter", "plant")


def _timed(spent: dict[str, float], part: str, fn: Callable[..., Any]) -> Callable[..., Any]:
    def run(*args: Any, **kwargs: Any) -> Any:
        start = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            spent[part] += time.perf_counter() - start

    return run


def _rta_wrapper(env: Any) -> RTAWrapper | None:
    while env is not None:
        if isinstance(env, RTAWrapper):
            return env
        env = getattr(env, "env", None)
    return None


def breakdown(config: Any, steps: int) -> tuple[dict[str, float], float, float]:
    """Seconds per part of one rollout of `steps` steps, its total, and one update's time."""
    learner = build_learner(config)
    model = learner.model
    model.n_steps = steps
    model.rollout_buffer.buffer_size = steps
    model.rollout_buffer.reset()
    spent = dict.fromkeys(PARTS, 0.0)
    model.policy.forward = _timed(spent, "forward", model.policy.forward)
    env = model.env.envs[0]
    base = env.unwrapped
    base.step = _timed(spent, "plant", base.step)
    wrapper = _rta_wrapper(env)
    if wrapper is not None:
        wrapper.rta.filter = _timed(spent, "filter", wrapper.rta.filter)  # type: ignore[method-assign]
        wrapper.rta.backup = _timed(spent, "filter", wrapper.rta.backup)  # type: ignore[method-assign]
    _, callback = model._setup_learn(steps, callback=learner.rewriter)
    callback.on_training_start(locals(), globals())
    start = time.perf_counter()
    model.collect_rollouts(model.env, callback, model.rollout_buffer, n_rollout_steps=steps)
    total = time.perf_counter() - start
    start = time.perf_counter()
    model.train()
    update = time.perf_counter() - start
    return spent, total, update


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="docking2d")
    parser.add_argument("--rtas", nargs="+", default=["none", "explicit_simplex", "implicit_asif"])
    parser.add_argument("--preset", default="sb3")
    parser.add_argument("--task-variant", default="act3")
    parser.add_argument("--steps", type=int, default=4096, help="rollout steps per RTA")
    parser.add_argument(
        "--no-kl-stop",
        action="store_true",
        help="ppo.target_kl: null, so the update runs every epoch (its upper bound)",
    )
    args = parser.parse_args(argv)
    overrides: dict[str, object] = {"task_variant": args.task_variant}
    if args.no_kl_stop:
        overrides["ppo.target_kl"] = None
    th.set_num_threads(1)
    print(
        f"{'rta':17} {'forward':>8} {'filter':>8} {'plant':>8} {'rest':>8} {'rollout':>8}"
        f" {'update':>8}   (µs per rollout step; {args.env}, {args.preset}, {args.steps} steps)"
    )
    for rta in args.rtas:
        config, _ = resolve_config(
            RunSpec(
                env=args.env,
                algo="ppo",
                rta=rta,
                config="baseline" if rta == "none" else "rta_punishment",
                seed=0,
                preset=args.preset,
                overrides=overrides,
            )
        )
        spent, total, update = breakdown(config, args.steps)
        rest = total - sum(spent.values())
        per = [1e6 * v / args.steps for v in (*spent.values(), rest, total, update)]
        print(f"{rta:17} " + " ".join(f"{v:8.0f}" for v in per), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
