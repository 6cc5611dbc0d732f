"""Benchmark the RTA filters: per-call latency, and PPO training throughput with each filter.

Everything runs in one process, interleaved, so the figures compare like with like on a
noisy machine; report ratios and medians.

    python scripts/bench_rta.py                 # full run (a few minutes)
    python scripts/bench_rta.py --quick         # smaller sample, for a smoke check
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

import rta_ablation  # noqa: F401  (registers the envs)
from rta_ablation import rta
from rta_ablation.envs import make_env
from rta_ablation.rta import RTAWrapper

N = 0.001027


def sample_docking(dim: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Half the states near the speed limit (where filters work), half well inside it."""
    d = rng.uniform(25.0, 190.0)
    r = rng.normal(size=dim)
    v = rng.normal(size=dim)
    near = rng.random() < 0.5
    speed = (0.2 + 2 * N * d) * (rng.uniform(0.85, 1.02) if near else rng.uniform(0.0, 0.6))
    state = np.concatenate([d * r / np.linalg.norm(r), speed * v / np.linalg.norm(v)])
    return state, rng.uniform(-1.0, 1.0, dim)


def sample_pendulum(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    return np.array([rng.uniform(-1.0, 1.0), rng.uniform(-4.0, 4.0)]), rng.uniform(-15, 15, 1)


def latency(calls: int, seed: int = 0) -> None:
    print(f"\n## Per-call latency ({calls} random states each; µs)\n")
    print("| env | filter | median | p10 | p90 | intervened | QP solved |")
    print("|---|---|---:|---:|---:|---:|---:|")
    cases = [("pendulum", "implicit_simplex")] + [
        (env, name) for env in ("docking2d", "docking3d") for name in rta.FILTER_NAMES
    ]
    for env_name, name in cases:
        f = rta.make(name, env_name)
        rng = np.random.default_rng(seed)
        dim = 3 if env_name == "docking3d" else 2
        inputs = [
            sample_pendulum(rng) if env_name == "pendulum" else sample_docking(dim, rng)
            for _ in range(calls)
        ]
        times = np.empty(calls)
        intervened = solved = 0
        for i, (s, u) in enumerate(inputs):
            t0 = time.perf_counter()
            res = f.filter(s, u)
            times[i] = time.perf_counter() - t0
            intervened += res.intervened
            solved += res.solver_status not in ("", "skipped")
        p10, med, p90 = np.percentile(times * 1e6, [10, 50, 90])
        print(
            f"| {env_name} | {name} | {med:.1f} | {p10:.1f} | {p90:.1f} | "
            f"{intervened / calls:.0%} | {solved / calls:.0%} |"
        )


def ppo_throughput(n_steps: int, repeats: int, env_name: str) -> None:
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    conditions = ["none", *rta.FILTER_NAMES]

    def make(cond: str):
        env = make_env(env_name)
        return env if cond == "none" else RTAWrapper(env, rta.make(cond, env))

    models = {
        cond: PPO(
            "MlpPolicy",
            make(cond),
            n_steps=n_steps,
            batch_size=n_steps,
            n_epochs=34,
            learning_rate=0.001344,
            gamma=0.988633,
            gae_lambda=0.904496,
            seed=0,
            policy_kwargs={"net_arch": [64, 64]},
            device="cpu",
            verbose=0,
        )
        for cond in conditions
    }
    for model in models.values():  # warm-up: allocations, first episode
        model.learn(n_steps, reset_num_timesteps=False)
    rates: dict[str, list[float]] = {c: [] for c in conditions}
    rng = np.random.default_rng(0)
    for _ in range(repeats):
        for cond in rng.permutation(conditions):
            t0 = time.perf_counter()
            models[cond].learn(n_steps, reset_num_timesteps=False)
            rates[cond].append(n_steps / (time.perf_counter() - t0))
    print(
        f"\n## PPO rollout + update throughput on {env_name} "
        f"(n_steps={n_steps}, full batch, 34 epochs; {repeats} interleaved repeats)\n"
    )
    print("| filter | steps/s (median) | ratio to no RTA (median of paired ratios) | min ratio |")
    print("|---|---:|---:|---:|")
    base = rates["none"]
    for cond in conditions:
        ratios = [r / b for r, b in zip(rates[cond], base, strict=True)]
        print(
            f"| {cond} | {statistics.median(rates[cond]):.0f} | "
            f"{statistics.median(ratios):.3f} | {min(ratios):.3f} |"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sample sizes")
    parser.add_argument("--calls", type=int, default=None, help="latency sample size")
    parser.add_argument("--n-steps", type=int, default=None, help="PPO rollout length")
    parser.add_argument("--repeats", type=int, default=None, help="interleaved PPO repeats")
    parser.add_argument("--env", default="docking2d", choices=["docking2d", "docking3d"])
    args = parser.parse_args()
    calls = args.calls or (500 if args.quick else 5000)
    n_steps = args.n_steps or (1024 if args.quick else 4096)
    repeats = args.repeats or (1 if args.quick else 5)
    latency(calls)
    ppo_throughput(n_steps, repeats, args.env)


if __name__ == "__main__":
    main()
