"""Seconds per evaluation episode-step of two checkouts, side by side, with their rows.

Each checkout is timed in its own worker process (`--old SRC` and `--new SRC` first on
PYTHONPATH), the two alternating, `--repeats` times; the medians and their ratio are
printed per case. A case is one periodic evaluation of one run as a training plays it
(`Evaluator.for_runs([run])`: `--episodes` episodes with the run's filter and as many
without; a run without RTA plays only the latter), timed after one untimed evaluation that
builds the envs. Cases: each `--env`, without RTA and with each of the four filters, for
an untrained policy of each `--algo` (seeded) and for each trained model given by
`--trained RUN_DIR` (its own env and algorithm). Episodes are capped at `--max-steps`
(trained SAC docking agents run to the limit). The rows of both checkouts are compared
byte for byte (their SHA-256). `--forward per_row batched` times the new checkout once per
`evaluation.forward` mode (the old one in `--old-forward`, or its default: a checkout older
than the setting has only per-row rows); a batched forward
pass is not bitwise, so its rows are compared by episode outcome instead (success,
termination reason and length) and by the largest difference in return.

`--group K` makes each case K trainings of a group (untrained: seeds 0 … K−1; trained: the
model K times, each labelled with its own seed), their evaluations at one step: the new
checkout plays them together (`evaluation.evaluate_together`, as a group of seeds does),
the old one one after another. Rows are compared over all K trainings.

    git worktree add ../e8d5987 e8d5987
    python benchmarks/bench_vector_eval.py --old ../e8d5987/src --new src \
        --trained results/reproduction_docking2d_sac/runs/docking2d_sac_explicit_simplex_*
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path
from typing import Any

FILTERS = ("none", "explicit_simplex", "implicit_simplex", "explicit_asif", "implicit_asif")

WORKER = r"""
import dataclasses, hashlib, json, sys, time
from pathlib import Path
import torch as th
th.set_num_threads(1)
from rta_ablation.training import RunSpec
from rta_ablation.training.evaluation import Evaluator
from rta_ablation.training.run import build_learner
from rta_ablation.training.algorithms import load_model
try:
    from rta_ablation.rows import rows_to_csv
    from rta_ablation.training.resolve import resolve, resolve_config
    from rta_ablation.training.run_folder import load_run_config

    def complete(config):
        return resolve(config).config
except ImportError:  # a tree older than training/resolve.py (the baseline compared with)
    from rta_ablation.training.run import _complete as complete
    from rta_ablation.training.run import load_run_config, resolve_config, rows_to_csv

def tolerant_config(run_dir):
    # The run's config; for a tree older than the run, without the keys it does not know
    # (newer settings at their defaults, which give that tree's rows).
    try:
        return load_run_config(run_dir)
    except Exception:
        import dataclasses as dc
        import yaml
        from rta_ablation.training.config import RunConfig, from_dict

        def prune(cls, data):
            fields = {f.name: f for f in dc.fields(cls)}
            out = {}
            for key, value in data.items():
                if key not in fields:
                    continue
                factory = fields[key].default_factory
                inner = factory() if factory is not dc.MISSING else None
                if isinstance(value, dict) and dc.is_dataclass(inner):
                    value = prune(type(inner), value)
                out[key] = value
            return out

        data = yaml.safe_load((Path(run_dir) / "config.yaml").read_text())
        return from_dict(RunConfig, prune(RunConfig, data), where="config.yaml")


try:
    from rta_ablation.training.evaluation import evaluate_together
except ImportError:  # a tree older than evaluations played together
    evaluate_together = None

cases = json.loads(sys.argv[1])
out = []
for case in cases:
    group = case.get("group", 1)
    if case["trained"]:
        base = complete(tolerant_config(Path(case["trained"])))
        models = [load_model(base, Path(case["trained"]) / "model.zip")] * group
    else:
        overrides = {"task_variant": "act3"}
        if case["algo"] == "sac":
            overrides["sac.buffer_size"] = 1000
        models = []
        for k in range(group):
            base, _ = resolve_config(RunSpec(env=case["env"], algo=case["algo"], rta="none",
                                             seed=k, preset=case["preset"], overrides=overrides))
            models.append(build_learner(base).model)
    config = dataclasses.replace(
        base, rta=case["rta"],
        env_overrides={**base.env_overrides, "max_steps": case["max_steps"]},
    )
    # A group's trainings: one run each, labelled by its own seed.
    evaluators = [Evaluator.for_runs([dataclasses.replace(config, seed=config.seed + k)])
                  for k in range(group)]
    for evaluator in evaluators:
        if case["forward"]:
            evaluator.forward = case["forward"]
    pairs = list(zip(evaluators, models))

    def play():
        if group > 1 and evaluate_together is not None:
            found = evaluate_together(pairs, "train", 0, case["episodes"])
            return [per_run[0] for per_run in found]
        return [e.evaluate(m, "train", 0, case["episodes"])[0] for e, m in pairs]

    play()
    start = time.perf_counter()
    per_training = play()
    seconds = time.perf_counter() - start
    rows = [r for rows in per_training for r in rows]
    text = "".join(rows_to_csv(rows_, evaluators[0].components) for rows_ in per_training)
    out.append({"seconds": seconds, "steps": sum(r.length for r in rows),
                "sha": hashlib.sha256(text.encode()).hexdigest(),
                "outcomes": [[r.success, r.termination_reason, r.length] for r in rows],
                "returns": [r.return_ for r in rows]})
print(json.dumps(out))
"""


def run_worker(src: str, cases: list[dict[str, Any]], forward: str | None) -> list[dict[str, Any]]:
    env = {**os.environ, "PYTHONPATH": str(Path(src).resolve())}
    cases = [{**case, "forward": forward} for case in cases]
    done = subprocess.run(
        [sys.executable, "-c", WORKER, json.dumps(cases)],
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    if done.returncode != 0:
        raise SystemExit(f"worker for {src} failed:\n{done.stderr[-3000:]}")
    result: list[dict[str, Any]] = json.loads(done.stdout.strip().splitlines()[-1])
    return result


def trained_case(run_dir: Path) -> tuple[str, str, str]:
    """(env, algo, label) of a trained run folder, from its config."""
    import yaml

    config = yaml.safe_load((run_dir / "config.yaml").read_text())
    return str(config["env"]), str(config["algo"]), f"trained {config['algo']} {run_dir.name}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--old", required=True, help="src folder of the older checkout")
    parser.add_argument("--new", default="src", help="src folder of the newer checkout")
    parser.add_argument("--env", nargs="+", default=["docking2d", "docking3d"])
    parser.add_argument("--algo", nargs="+", default=["sac", "ppo"])
    parser.add_argument("--preset", default="spinup")
    parser.add_argument("--trained", nargs="*", default=[], type=Path, help="run folders")
    parser.add_argument("--episodes", type=int, default=10, help="episodes per mode")
    parser.add_argument("--max-steps", type=int, default=300)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--forward", nargs="+", default=["per_row"], help="evaluation.forward modes of --new"
    )
    parser.add_argument(
        "--old-forward",
        help="evaluation.forward of --old, for a checkout that has the setting (default: "
        "its own default; a checkout older than the setting has only per-row rows)",
    )
    parser.add_argument(
        "--group",
        type=int,
        default=1,
        help="trainings per case, as a group's seeds (their evaluations played together "
        "where the checkout can; the old one plays them one after another)",
    )
    parser.add_argument("--out", type=Path, help="write the table as JSON")
    args = parser.parse_args(argv)

    cases: list[dict[str, Any]] = []
    labels: list[str] = []
    policies = [(env, algo, None, f"untrained {algo}") for env in args.env for algo in args.algo]
    policies += [(*trained_case(d)[:2], str(d), trained_case(d)[2]) for d in args.trained]
    for env, algo, trained, label in policies:
        for rta in FILTERS:
            cases.append(
                {
                    "env": env,
                    "algo": algo,
                    "rta": rta,
                    "preset": args.preset,
                    "trained": trained,
                    "episodes": args.episodes,
                    "max_steps": args.max_steps,
                    "group": args.group,
                }
            )
            labels.append(f"{env:9s} {label[:60]:60s} {rta}")
    sides = {
        "old": (args.old, args.old_forward),
        **{f"new {f}": (args.new, f) for f in args.forward},
    }
    timings: dict[str, list[list[dict[str, Any]]]] = {side: [] for side in sides}
    for repeat in range(args.repeats):
        for side, (src, forward) in sides.items():
            timings[side].append(run_worker(src, cases, forward))
            print(f"repeat {repeat + 1}/{args.repeats}: {side} done", file=sys.stderr)

    table = []
    news = [side for side in sides if side != "old"]
    head = " ".join(f"{side + ' us':>16s} {'ratio':>6s} {'rows':>9s}" for side in news)
    print(f"{'case':90s} {'steps':>6s} {'old us':>8s} {head}")
    for i, label in enumerate(labels):
        median = {
            side: statistics.median(1e6 * t[i]["seconds"] / t[i]["steps"] for t in runs)
            for side, runs in timings.items()
        }
        old_rows = timings["old"][0][i]
        entry: dict[str, Any] = {"case": label, "steps": old_rows["steps"], "old_us": median["old"]}
        cells = []
        for side in news:
            shas = {t[i]["sha"] for t in timings["old"] + timings[side]}
            new_rows = timings[side][0][i]
            if len(shas) == 1:
                same = "identical"
            elif new_rows["outcomes"] == old_rows["outcomes"]:
                gap = max(
                    abs(a - b)
                    for a, b in zip(new_rows["returns"], old_rows["returns"], strict=True)
                )
                same = f"Δ{gap:.1e}"
            else:
                same = "OUTCOMES"
            ratio = median["old"] / median[side]
            cells.append(f"{median[side]:16.1f} {ratio:6.2f} {same:>9s}")
            entry[side] = {"us": median[side], "ratio": ratio, "rows": same}
        print(f"{label:90s} {old_rows['steps']:6d} {median['old']:8.1f} " + " ".join(cells))
        table.append(entry)
    for side in news:
        ratios = [row[side]["ratio"] for row in table]
        total_old = sum(row["old_us"] * row["steps"] for row in table)
        total_new = sum(row[side]["us"] * row["steps"] for row in table)
        print(
            f"{side}: median ratio {statistics.median(ratios):.2f} (min {min(ratios):.2f}, "
            f"max {max(ratios):.2f}); all cases' steps together {total_old / total_new:.2f}"
        )
    if args.out:
        args.out.write_text(json.dumps(table, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
