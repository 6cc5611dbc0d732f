"""Measure the grid runner's scaling: the smoke grid with 1 and 2 local workers, and on a
local Ray instance this script starts itself, each into a fresh results folder.

    python benchmarks/bench_grid.py [--grid configs/smoke.yaml] [--ray-cpus 2]

Prints wall times, trainings per minute and the speed-up ratios. Run it on an otherwise
idle machine: the workers compete for its cores.
"""

from __future__ import annotations

import argparse
import io
import tempfile
import time
from pathlib import Path

from rta_ablation.experiment.grid import load_grid, plan_grid
from rta_ablation.experiment.runner import run_grid


def timed(grid: Path, workers: int, backend: str, root: Path) -> float:
    plan = plan_grid(load_grid(grid), root / f"{backend}-{workers}")
    t0 = time.perf_counter()
    outcome = run_grid(plan, workers=workers, backend=backend, stream=io.StringIO(), poll=0.5)
    seconds = time.perf_counter() - t0
    if outcome.failed or outcome.done != len(plan.trainings):
        raise SystemExit(f"{backend} x{workers}: {outcome}")
    return seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grid", type=Path, default=Path("configs/smoke.yaml"))
    parser.add_argument("--ray-cpus", type=int, default=2)
    parser.add_argument("--no-ray", action="store_true")
    args = parser.parse_args()
    trainings = len(plan_grid(load_grid(args.grid)).trainings)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        times = {
            "local x1": timed(args.grid, 1, "local", root),
            "local x2": timed(args.grid, 2, "local", root),
        }
        if not args.no_ray:
            import ray

            t0 = time.perf_counter()
            ray.init(num_cpus=args.ray_cpus, include_dashboard=False, log_to_driver=False)
            startup = time.perf_counter() - t0
            try:
                times[f"ray x{args.ray_cpus}"] = timed(args.grid, args.ray_cpus, "ray", root)
            finally:
                ray.shutdown()
            print(f"(Ray start-up, not counted: {startup:.1f} s)")
    base = times["local x1"]
    print(f"\n{args.grid}: {trainings} trainings\n")
    print("| backend | wall (s) | trainings/min | speed-up vs 1 worker |")
    print("|---|---:|---:|---:|")
    for name, seconds in times.items():
        print(f"| {name} | {seconds:.1f} | {trainings / seconds * 60:.1f} | {base / seconds:.2f} |")


if __name__ == "__main__":
    main()
