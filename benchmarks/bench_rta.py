"""Benchmark the RTA filters: per-call latency, and PPO training throughput with each filter.

Everything runs in one process, interleaved, so the figures compare like with like on a
noisy machine; report ratios and medians.

    python benchmarks/bench_rta.py                 # full run (a few minutes)
    python benchmarks/bench_rta.py --quick         # smaller sample, for a smoke check
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

import rta_ablation  # noqa: F401  (registers the envs)
from rta_ablation import rta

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
    print("| env | filter | median | p10 | p90 | intervened | closed form | OSQP |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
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
        intervened = projected = solved = 0
        for i, (s, u) in enumerate(inputs):
            t0 = time.perf_counter()
            res = f.filter(s, u)
            times[i] = time.perf_counter() - t0
            intervened += res.intervened
            projected += res.solver_status == "projected"
            solved += res.solver_status not in ("", "skipped", "projected")
        p10, med, p90 = np.percentile(times * 1e6, [10, 50, 90])
        print(
            f"| {env_name} | {name} | {med:.1f} | {p10:.1f} | {p90:.1f} | "
            f"{intervened / calls:.0%} | {projected / calls:.0%} | {solved / calls:.1%} |"
        )


def ppo_throughput(n_steps: int, repeats: int, env_name: str, preset: str) -> None:
    """The project's own training stack (preset, callback layer, vector env), as a run uses
    it: `rta_no_punishment` with each filter against `baseline` without one.

    KL early stopping is off here so that every condition does the same 34 gradient epochs
    per update: with it on, the epochs actually run depend on the data each filter
    produces, and the comparison would measure that instead of the filter's cost.
    """
    from rta_ablation.training import RunSpec, build_learner, resolve_config

    torch.set_num_threads(1)
    conditions = ["none", *rta.FILTER_NAMES]
    learners = {}
    for cond in conditions:
        spec = RunSpec(
            env=env_name,
            algo="ppo",
            rta=cond,
            preset=preset,
            seed=0,
            config="baseline" if cond == "none" else "rta_no_punishment",
            overrides={"ppo.n_steps": n_steps, "ppo.target_kl": None},
        )
        config, _ = resolve_config(spec)
        learners[cond] = build_learner(config)

    def learn(cond: str) -> None:
        learner = learners[cond]
        learner.model.learn(n_steps, callback=learner.rewriter, reset_num_timesteps=False)

    for cond in conditions:  # warm-up: allocations, first episode
        learn(cond)
    rates: dict[str, list[float]] = {c: [] for c in conditions}
    rng = np.random.default_rng(0)
    for _ in range(repeats):
        for cond in rng.permutation(conditions):
            t0 = time.perf_counter()
            learn(str(cond))
            rates[str(cond)].append(n_steps / (time.perf_counter() - t0))
    print(
        f"\n## PPO rollout + update throughput on {env_name} (preset {preset}, "
        f"n_steps={n_steps}, full batch, 34 epochs, no KL stop; {repeats} interleaved "
        "repeats)\n"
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
    parser.add_argument("--preset", default="sb3", help="PPO preset (sb3 or spinup)")
    args = parser.parse_args()
    calls = args.calls or (500 if args.quick else 5000)
    n_steps = args.n_steps or (1024 if args.quick else 4096)
    repeats = args.repeats or (1 if args.quick else 5)
    latency(calls)
    ppo_throughput(n_steps, repeats, args.env, args.preset)


if __name__ == "__main__":
    main()
