"""Wall time of one evaluation played sequentially and batched, side by side.

Both modes run in this process, alternating, with the same policy (an untrained model of the
preset, seeded) and the same seeds: per scenario, each repeat times one `Evaluator.evaluate`
of `--episodes` episodes with the run's RTA and as many without (as an evaluation during
training does), after one untimed evaluation that builds the envs (a training keeps them).
Scenarios: Docking2D with the explicit simplex, with the implicit ASIF (whose episodes keep
their sequential order on one instance), Docking2D without RTA, and the pendulum with the
implicit simplex. Prints each repeat, the medians, their ratio and whether the rows of the
two modes are byte-identical.

    python benchmarks/bench_batched_eval.py --episodes 10 --repeats 5 --max-steps 200
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import torch as th

from rta_ablation.rows import rows_to_csv
from rta_ablation.training import RunSpec
from rta_ablation.training.evaluation import Evaluator
from rta_ablation.training.resolve import resolve_config
from rta_ablation.training.run import build_learner

SCENARIOS = (
    ("docking2d", "explicit_simplex"),
    ("docking2d", "implicit_asif"),
    ("docking2d", "none"),
    ("pendulum", "implicit_simplex"),
)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algo", default="ppo", help="ppo or sac")
    parser.add_argument("--preset", default="spinup")
    parser.add_argument("--task-variant", default="act3")
    parser.add_argument("--episodes", type=int, default=10, help="episodes per mode")
    parser.add_argument("--max-steps", type=int, default=200, help="episode step limit")
    parser.add_argument("--repeats", type=int, default=5, help="timed evaluations per mode")
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    args = parser.parse_args(argv)
    th.set_num_threads(args.threads)
    for env, rta in SCENARIOS:
        overrides = {
            "task_variant": args.task_variant,
            "env_overrides": {"max_steps": args.max_steps},
        }
        if args.algo == "sac":
            overrides["sac.buffer_size"] = 1000
        config, _ = resolve_config(
            RunSpec(
                env=env, algo=args.algo, rta=rta, seed=0, preset=args.preset, overrides=overrides
            )
        )
        model = build_learner(config).model
        evaluators = {}
        texts = {}
        for name in ("sequential", "batched"):
            evaluator = Evaluator.for_runs([config])
            evaluator.batched = name == "batched"
            t0 = time.perf_counter()
            (rows,) = evaluator.evaluate(model, "final", 0, args.episodes)
            print(f"{env} {rta}: {name} first evaluation {time.perf_counter() - t0:.2f} s")
            evaluators[name], texts[name] = evaluator, rows_to_csv(rows, evaluator.components)
        seconds: dict[str, list[float]] = {"sequential": [], "batched": []}
        for repeat in range(args.repeats):
            for name, evaluator in evaluators.items():
                t0 = time.perf_counter()
                (rows,) = evaluator.evaluate(model, "final", 0, args.episodes)
                seconds[name].append(time.perf_counter() - t0)
                if rows_to_csv(rows, evaluator.components) != texts[name]:
                    raise AssertionError(f"{name} rows changed between repeats")
                print(f"repeat {repeat}: {name:10s} {seconds[name][-1]:.3f} s", flush=True)
        steps = sum(r.length for r in rows)
        sequential, batched = (statistics.median(seconds[k]) for k in ("sequential", "batched"))
        print(
            f"{env} {args.algo} rta={rta}: median sequential {sequential:.3f} s, batched "
            f"{batched:.3f} s, ratio {sequential / batched:.2f}; {len(rows)} episodes, "
            f"{steps} env steps; rows byte-identical: "
            f"{'yes' if texts['sequential'] == texts['batched'] else 'NO'}",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
