"""What checkpoints cost: the same short training without and with them, side by side.

Trains one paper-preset run (SAC Docking2D `spinup`, `act3`, `rta_punishment` + explicit
simplex by default) for `--steps` steps, alternately with `checkpoint_every: 0` and with
`--every`, `--repeats` times in this one process, and prints per repeat the wall times and
their ratio, and the checkpoints' own figures (each write's wall time, the file's size),
from which it prices the default interval at the paper's budget:

    overhead = (seconds per checkpoint × (budget / default interval + 1))
               / (budget / training steps per second)

    python benchmarks/bench_checkpoint.py [--algo sac|ppo] [--steps 10000] [--every 1000]
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import tempfile
import time
from pathlib import Path

import cloudpickle

from rta_ablation.report.paper import PAPER_BUDGETS
from rta_ablation.rows import EpisodeRow
from rta_ablation.training import RunSpec, train
from rta_ablation.training.config import DEFAULT_CHECKPOINT_EVERY

_SAMPLE_ROWS: list[EpisodeRow] = []


def _rows_cost(count: int) -> float:
    """Seconds to pickle `count` episode rows like the run's (the periodic rows a
    checkpoint holds late in a paper-budget training), median of 3."""
    rows = [
        dataclasses.replace(
            _SAMPLE_ROWS[i % len(_SAMPLE_ROWS)],
            episode=i,
            return_=float(i) * 1e-3,
            components=dict(_SAMPLE_ROWS[i % len(_SAMPLE_ROWS)].components),
        )
        for i in range(count)
    ]  # distinct objects, as a training's rows are (pickle would share repeated ones)
    times = []
    for _ in range(3):
        start = time.perf_counter()
        cloudpickle.dumps(rows)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _run(args: argparse.Namespace, every: int, out: Path) -> dict[str, float]:
    overrides = {
        "total_timesteps": args.steps,
        "checkpoint_every": every,
        "task_variant": "act3",
        "evaluation.every": args.eval_every,
        "evaluation.episodes": 10,
        "evaluation.final_episodes": 10,
    }
    start = time.perf_counter()
    result = train(
        RunSpec(
            env=args.env,
            algo=args.algo,
            rta="explicit_simplex",
            config="rta_punishment",
            seed=1630,
            preset=args.preset,
            out_dir=out,
            overrides=overrides,
        )
    )
    wall = time.perf_counter() - start
    p = result.provenance
    c = p.checkpoints
    global _SAMPLE_ROWS
    _SAMPLE_ROWS = list(result.final_rows)
    return {
        "wall": wall,
        "train": p.train_time_s,
        "steps_per_s": p.steps_per_s,
        "written": float(c.get("written", 0)),
        "seconds": float(c.get("seconds", 0.0)),
        "bytes": float(c.get("last_bytes", 0)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algo", choices=("sac", "ppo"), default="sac")
    parser.add_argument("--env", default="docking2d")
    parser.add_argument("--preset", default=None, help="default: spinup (SAC), sb3 (PPO)")
    parser.add_argument("--steps", type=int, default=10_000)
    parser.add_argument("--every", type=int, default=1_000)
    parser.add_argument("--eval-every", type=int, default=5_000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    args.preset = args.preset or ("spinup" if args.algo == "sac" else "sb3")
    ratios, per_write, sizes, rates = [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for repeat in range(args.repeats):
            order = (0, args.every) if repeat % 2 == 0 else (args.every, 0)
            found = {}
            for every in order:
                found[every] = _run(args, every, Path(tmp) / f"r{repeat}-{every}")
            off, on = found[0], found[args.every]
            ratio = on["wall"] / off["wall"]
            ratios.append(ratio)
            per_write.append(on["seconds"] / max(on["written"], 1.0))
            sizes.append(on["bytes"])
            rates.append(off["steps_per_s"])
            print(
                f"repeat {repeat + 1}: wall {off['wall']:.1f} s without, {on['wall']:.1f} s with "
                f"{on['written']:.0f} checkpoints (ratio {ratio:.4f}); "
                f"{per_write[-1] * 1000:.1f} ms and {on['bytes'] / 1e6:.2f} MB a checkpoint; "
                f"{off['steps_per_s']:.0f} training steps/s",
                flush=True,
            )
    budget = PAPER_BUDGETS[(args.algo, args.env)]
    writes = budget // DEFAULT_CHECKPOINT_EVERY + 1
    seconds = statistics.median(per_write)
    train_s = budget / statistics.median(rates)
    # Late in a paper-budget training a checkpoint also holds every periodic row so far:
    # the preset's schedule, 10 + 10 episodes an evaluation, for up to 4 runs sharing it.
    every_eval = 1_000 if args.algo == "sac" else 10_564
    late_rows = (budget // every_eval + 1) * 20 * 4
    rows_s = _rows_cost(late_rows)
    print(
        f"median ratio with/without at every {args.every:,} steps: {statistics.median(ratios):.4f}"
        f" ({args.steps // args.every} checkpoints in {args.steps:,} steps)"
    )
    print(
        f"pickling {late_rows:,} periodic rows (a 4-filter training's at its end): "
        f"{rows_s * 1000:.0f} ms more a checkpoint at most"
    )
    worst = writes * (seconds + rows_s)
    print(
        f"default interval {DEFAULT_CHECKPOINT_EVERY:,} at the paper's budget {budget:,}: "
        f"{writes} checkpoints x {seconds * 1000:.1f} ms ({seconds * 1000 + rows_s * 1000:.0f} "
        f"ms with the late rows) = {worst:.1f} s at most of {train_s / 60:.0f} min training "
        f"({100 * worst / train_s:.3f} %); a checkpoint is {statistics.median(sizes) / 1e6:.2f} "
        "MB here (it grows with the rows)"
    )


if __name__ == "__main__":
    main()
