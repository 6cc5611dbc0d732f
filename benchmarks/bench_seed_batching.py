"""The stacked SAC update on one core: K agents' gradient steps as one, against K lean ones.

Measures, with `torch.set_num_threads(1)`, the cost per agent-update of the gradient steps
of K SAC agents of the `spinup` preset (actor and twin critics of [64, 64] ReLU layers,
batch 256, Adam lr 0.001, τ 0.005, γ 0.99, fixed α 0.2, calls of 50 gradient steps), on
synthetic full replay buffers (Gaussian observations and rewards, uniform actions, 1%
terminal, 10,000 rows):

- lean: K models built by the project (`lean_sac.LeanSAC`, bitwise SB3's update), each
  trained by its own `train(50, 256)`, round robin;
- stacked: `stacked_sac.SeedStack` over the same K models (each layer one `baddbmm` for
  all agents, one Adam step, one Polyak average), what `training.group` runs;
- per-agent products (`--control`): `SeedStack(batched=False)`, each agent's products its
  own `F.linear`, which is bitwise the lean update (a check, not a path to use).

Per K the arms are timed alternately in one process; the table gives medians over the
repeats of ms per agent-update and the speed-ups. SB3's own `SAC.train` is timed for
reference.

The drift table: agent 0 of stacks of 1 and of `--drift-k` agents against the lean update
of the same model, each drawing from the same seeded random streams (the stack draws each
agent's samples and noise inside that agent's streams, as the lean update does); after N
updates it gives whether agent 0's parameters (actor, critics, target critics) are bitwise
the lean model's, max |Δθ| and ‖Δθ‖₂/‖θ‖₂.

    .venv/bin/python benchmarks/bench_seed_batching.py --env docking2d --k 1 2 4 8 16 \
        --updates 200 --repeats 3 --control
"""

from __future__ import annotations

import argparse
import copy
import gc
import os
import statistics
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from functools import partial

import numpy as np
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.vec_env import DummyVecEnv

from rta_ablation.training import RunSpec, algorithms, checkpoint, make_plain_env, resolve_config
from rta_ablation.training.lean_sac import LeanSAC
from rta_ablation.training.stacked_sac import SeedStack


def build_models(env: str, seeds: Sequence[int], lean: bool = True) -> list[SAC]:
    """Models of the spinup preset built by the project, with full synthetic buffers."""
    paths = algorithms.FastPaths(lean_sac_update=lean)
    models = []
    for seed in seeds:
        config, _ = resolve_config(RunSpec(env=env, algo="sac", preset="spinup", seed=seed))
        vec_env = DummyVecEnv([partial(make_plain_env, config)])
        model = algorithms.build_model(config, vec_env, paths=paths)
        assert isinstance(model, SAC) and isinstance(model, LeanSAC) is lean
        model.set_logger(Logger(None, []))
        fill_buffer(model, np.random.default_rng(10_000 + seed))
        models.append(model)
    return models


def fill_buffer(model: SAC, rng: np.random.Generator) -> None:
    """Fill the replay buffer with synthetic transitions (1% of them terminal)."""
    buffer = model.replay_buffer
    assert buffer is not None
    for name in ("observations", "next_observations", "rewards"):
        array = getattr(buffer, name)
        array[:] = rng.normal(size=array.shape)
    buffer.actions[:] = rng.uniform(-1.0, 1.0, size=buffer.actions.shape)
    buffer.dones[:] = rng.random(size=buffer.dones.shape) < 0.01
    buffer.timeouts[:] = 0.0
    buffer.full, buffer.pos = True, 0


class Streams:
    """Per agent, global random states seeded from its seed, swapped in by `draws(k)`."""

    def __init__(self, seeds: Sequence[int]) -> None:
        self.states = []
        for seed in seeds:
            np.random.seed(seed)  # noqa: NPY002 (SB3 samples from the global generator)
            th.manual_seed(seed)
            self.states.append(checkpoint.random_states())

    @contextmanager
    def draws(self, k: int) -> Iterator[None]:
        checkpoint.set_random_states(self.states[k])
        try:
            yield
        finally:
            self.states[k] = checkpoint.random_states()


def _params(model: SAC) -> th.Tensor:
    policy = model.policy
    tensors = [*policy.actor.parameters(), *policy.critic.parameters()]
    tensors += list(policy.critic_target.parameters())
    return th.cat([t.detach().reshape(-1) for t in tensors])


def _difference(mine: SAC, theirs: SAC) -> tuple[bool, float, float]:
    a, b = _params(mine), _params(theirs)
    delta = (a - b).abs()
    return th.equal(a, b), float(delta.max()), float(delta.norm() / b.norm())


def drift(
    env: str, checkpoints: Sequence[int], batch: int, k_big: int, batched: bool = True
) -> list[str]:
    """Agent 0 of a stack of 1 and of `k_big` against its lean update, same streams."""
    models = build_models(env, range(k_big))
    lean = copy.deepcopy(models[0])
    solo = copy.deepcopy(models[0])
    for model in (lean, solo):
        model.set_logger(models[0].logger)
    seeds = [1000 + i for i in range(k_big)]
    lean_streams, solo_streams, big_streams = Streams(seeds[:1]), Streams(seeds[:1]), Streams(seeds)
    solo_stack = SeedStack([solo], batched=batched)  # type: ignore[list-item]
    big_stack = SeedStack(models, batched=batched)  # type: ignore[arg-type]
    heads = ["K=1 vs lean", f"K={k_big} agent 0 vs lean", f"K={k_big} agent 0 vs K=1"]
    lines = [
        f"{'N':>5} | " + " | ".join(f"{head:>32}" for head in heads),
        f"{'':>5} | " + " | ".join(f"{'bitwise  max|Δθ|  ‖Δθ‖/‖θ‖':>32}" for _ in heads),
    ]
    done = 0
    for total in checkpoints:
        steps = total - done
        with lean_streams.draws(0):
            lean.train(gradient_steps=steps, batch_size=batch)
        solo_stack.train(steps, batch, solo_streams.draws)
        big_stack.train(steps, batch, big_streams.draws)
        done = total
        cells = [_difference(solo, lean), _difference(models[0], lean)]
        cells.append(_difference(models[0], solo))
        lines.append(
            f"{total:>5} | " + " | ".join(f"{eq!s:>9} {d:>11.3e} {r:>10.3e}" for eq, d, r in cells)
        )
        print(lines[-1], flush=True)
    return lines


def _timed(run: Callable[[], None]) -> float:
    gc.collect()
    t0 = time.perf_counter()
    run()
    return time.perf_counter() - t0


def timings(
    env: str,
    ks: Sequence[int],
    updates: int,
    per_call: int,
    batch: int,
    repeats: int,
    control: bool,
) -> list[str]:
    """The table of ms per agent-update, lean vs stacked (and per-agent products), per K."""
    calls = updates // per_call
    models = build_models(env, range(100, 100 + max(ks)))
    streams = Streams(range(max(ks)))
    for model in models:  # warm-up (the lean update builds its flat buffers on first use)
        model.train(gradient_steps=per_call, batch_size=batch)

    lines = [
        f"{'K':>3} | {'lean ms/agent-upd':>17} | {'stacked':>8} | {'speed-up':>8} | "
        "per-repeat speed-ups" + (" | per-agent products (speed-up)" if control else "")
    ]
    for k in ks:
        # Each arm its own copies (a stack needs agents at the same Adam step).
        group = [copy.deepcopy(m) for m in models[:k]]
        arms: list[tuple[str, Callable[[], None]]] = []

        def lean(group: Sequence[SAC] = group) -> None:
            for _ in range(calls):
                for model in group:
                    model.train(gradient_steps=per_call, batch_size=batch)

        arms.append(("lean", lean))
        for name, batched in (("stacked", True), *((("control", False),) if control else ())):
            copies = [copy.deepcopy(m) for m in models[:k]]
            stack = SeedStack(copies, batched=batched)  # type: ignore[arg-type]
            stack.train(per_call, batch, streams.draws)  # warm-up

            def run(stack: SeedStack = stack) -> None:
                for _ in range(calls):
                    stack.train(per_call, batch, streams.draws)

            arms.append((name, run))
        times: dict[str, list[float]] = {name: [] for name, _ in arms}
        for repeat in range(repeats):
            for name, run in arms if repeat % 2 == 0 else arms[::-1]:
                times[name].append(_timed(run) / (k * calls * per_call) * 1e3)
            print(
                f"K={k:>2} repeat {repeat}: "
                + ", ".join(f"{name} {values[-1]:.3f}" for name, values in times.items())
                + f" ms/agent-update ({os.getloadavg()[0]:.2f} load)",
                flush=True,
            )
        ratios = [a / b for a, b in zip(times["lean"], times["stacked"], strict=True)]
        s, t = statistics.median(times["lean"]), statistics.median(times["stacked"])
        line = f"{k:>3} | {s:>17.3f} | {t:>8.3f} | {s / t:>7.2f}x | " + " ".join(
            f"{r:.2f}" for r in ratios
        )
        if control:
            c = statistics.median(times["control"])
            line += f" | {c:.3f} ({s / c:.2f}x)"
        lines.append(line)

    sb3 = build_models(env, [100], lean=False)[0]
    sb3.train(gradient_steps=per_call, batch_size=batch)  # warm-up
    sb3_ms: list[float] = []
    lean_ms: list[float] = []
    for _ in range(repeats):
        for results, model in ((sb3_ms, sb3), (lean_ms, models[0])):

            def one(model: SAC = model) -> None:
                for _ in range(calls):
                    model.train(gradient_steps=per_call, batch_size=batch)

            results.append(_timed(one) / (calls * per_call) * 1e3)
    s, t = statistics.median(sb3_ms), statistics.median(lean_ms)
    lines.append(
        f"reference, one model: SB3 SAC.train {s:.3f} ms/update, lean {t:.3f} ms/update "
        f"(lean/SB3 speed {s / t:.2f}x)"
    )
    return lines


def _load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} {five:.2f} {fifteen:.2f} on {os.cpu_count()} CPUs"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="docking2d", choices=("docking2d", "docking3d"))
    parser.add_argument("--k", type=int, nargs="+", default=[1, 2, 4, 8, 16])
    parser.add_argument("--updates", type=int, default=200, help="per agent and repeat")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--per-call", type=int, default=50, help="gradient steps per call")
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--drift", type=int, nargs="*", default=[1, 10, 100, 1000])
    parser.add_argument("--drift-k", type=int, default=8)
    parser.add_argument(
        "--control",
        action="store_true",
        help="also time, and run the drift table of, per-agent F.linear products",
    )
    parser.add_argument("--skip-timing", action="store_true")
    args = parser.parse_args(argv)
    if args.updates % args.per_call:
        parser.error("--updates must be a multiple of --per-call")
    th.set_num_threads(1)
    print(
        f"{args.env}: torch {th.__version__}, 1 thread; {_load()}; "
        f"{args.updates} updates per agent and repeat in calls of {args.per_call}, "
        f"batch {args.batch_size}, {args.repeats} repeats",
        flush=True,
    )
    lines: list[str] = []
    if args.drift:
        lines += ["", "equality and drift (agent 0's actor, critics and target critics):"]
        lines += drift(args.env, args.drift, args.batch_size, args.drift_k)
    if args.drift and args.control:
        lines += ["", "control: the same with per-agent F.linear products (no baddbmm):"]
        lines += drift(args.env, args.drift, args.batch_size, args.drift_k, batched=False)
    if not args.skip_timing:
        lines += ["", f"medians of {args.repeats} alternating repeats:"]
        lines += timings(
            args.env,
            args.k,
            args.updates,
            args.per_call,
            args.batch_size,
            args.repeats,
            args.control,
        )
    lines.append(f"\n{args.env}: done; {_load()}")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
