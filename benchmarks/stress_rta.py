"""Long closed-loop safety run of every filter: many whole episodes per adversary.

Each case runs `--episodes` episodes (seeds 0, 1, …) for every adversarial policy of
`rta_ablation.rta.stress` and checks the statement docs/rta.md makes for it ("Where safety is
guaranteed, and where not"). Prints one table row per case and policy; exits with status 1
if any statement fails.

    python benchmarks/stress_rta.py                  # 50 episodes per case and policy
    python benchmarks/stress_rta.py --episodes 200 --workers 2
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import rta_ablation  # noqa: F401  (registers the envs)
from rta_ablation import rta
from rta_ablation.envs import make_env
from rta_ablation.rta.stress import (
    DOCKING_POLICIES,
    PENDULUM_POLICIES,
    StressResult,
    stress_episode,
)

Check = Callable[[StressResult, int], bool]


def no_violation(r: StressResult, horizon: int) -> bool:
    return r.violations == 0 and r.infeasible == 0


def own_barriers_kept(r: StressResult, horizon: int) -> bool:
    return r.barrier_violations == 0


def own_barriers_and_env_kept(r: StressResult, horizon: int) -> bool:
    return r.barrier_violations == 0 and r.violations == 0


def env_kept_own_barriers_to_rounding(r: StressResult, horizon: int) -> bool:
    # An ASIF meets its rows to the solver's 1e-12; its barriers sit 1e-6 inside the env's.
    return r.violations == 0 and r.infeasible == 0 and r.barrier_worst >= -1e-12


def second_order_only(r: StressResult, horizon: int) -> bool:
    return math.isnan(r.second_order_excess) or r.second_order_excess <= 1e-9


def after_window_only(r: StressResult, horizon: int) -> bool:
    return r.violations == 0 or r.backup_run_at_violation > horizon


@dataclass(frozen=True)
class Case:
    env: str
    filter: str
    profile: str = "paper"
    params: dict[str, Any] = field(default_factory=dict)
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    statement: str = "zero violations"
    check: Check = no_violation

    @property
    def label(self) -> str:
        extra = ", ".join(f"{k}={v}" for k, v in {**self.params, **self.env_kwargs}.items())
        return f"{self.profile}" + (f" ({extra})" if extra else "")


def cases() -> list[Case]:
    out = []
    for env in ("docking2d", "docking3d"):
        out += [
            Case(env, "explicit_simplex"),
            Case(env, "implicit_simplex"),
            Case(env, "explicit_asif", params={"barrier": "discrete"}),
            Case(env, "explicit_asif", statement="exit ≤ ‖Δv‖²/(2‖v‖)", check=second_order_only),
            Case(env, "implicit_asif", statement="exit ≤ ‖Δv‖²/(2‖v‖)", check=second_order_only),
        ]
        for name in ("explicit_simplex", "implicit_simplex"):
            statement, check = (
                ("own barriers and env kept", own_barriers_and_env_kept)
                if env == "docking2d"
                else ("own barriers kept", own_barriers_kept)
            )
            out.append(
                Case(
                    env,
                    name,
                    "act3",
                    env_kwargs={"discretization": "zoh"},
                    statement=statement,
                    check=check,
                )
            )
        # The `act3` task variant's env: the task's limit starts at the docking region's edge
        # (speed_limit_offset = 20 m), stricter than the explicit filters' barrier 0.2 + 2n·d.
        offset = {"speed_limit_offset": 20.0}
        out += [
            Case(
                env,
                "explicit_simplex",
                env_kwargs=offset,
                statement="own barriers kept",
                check=own_barriers_kept,
            ),
            Case(env, "implicit_simplex", env_kwargs=offset),
            Case(
                env,
                "explicit_asif",
                params={"barrier": "discrete"},
                env_kwargs=offset,
                statement="own barriers kept",
                check=own_barriers_kept,
            ),
            Case(
                env,
                "implicit_asif",
                env_kwargs=offset,
                statement="exit ≤ ‖Δv‖²/(2‖v‖)",
                check=second_order_only,
            ),
        ]
    out += [
        Case(
            "pendulum",
            "implicit_simplex",
            statement="violations only after the window",
            check=after_window_only,
        ),
        # C_eta (the explicit simplex's barriers) is invariant under its backup.
        Case(
            "pendulum",
            "explicit_simplex",
            statement="own barriers and env kept",
            check=own_barriers_and_env_kept,
        ),
        # Cheng et al.'s rows are feasible from every state of C_eta; the implicit ASIF's
        # condition is recursively feasible.
        *(
            Case(
                "pendulum",
                name,
                statement="zero violations, own barriers to 1e-12",
                check=env_kept_own_barriers_to_rounding,
            )
            for name in ("explicit_asif", "implicit_asif")
        ),
    ]
    return out


def run_case(args: tuple[Case, str, int]) -> dict[str, Any]:
    case, policy_name, episodes = args
    policies = PENDULUM_POLICIES if case.env == "pendulum" else DOCKING_POLICIES
    policy = policies[policy_name]
    env = make_env(case.env, **case.env_kwargs)
    f = rta.make(case.filter, env, case.profile, **case.params)
    horizon = int(getattr(f, "horizon", 0))
    totals = {"steps": 0, "interventions": 0, "violations": 0, "infeasible": 0}
    worst, failed_seeds, violating = 0.0, [], 0
    t0 = time.perf_counter()
    for seed in range(episodes):
        r = stress_episode(env, f, policy, seed)
        for key in totals:
            totals[key] += getattr(r, key)
        worst = min(worst, r.worst)
        violating += r.violations > 0
        if not case.check(r, horizon):
            failed_seeds.append(seed)
    return {
        "case": case,
        "policy": policy_name,
        "episodes": episodes,
        **totals,
        "violating_episodes": violating,
        "worst": worst,
        "failed": failed_seeds,
        "seconds": time.perf_counter() - t0,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=50, help="episodes per case and policy")
    parser.add_argument("--workers", type=int, default=2, help="processes")
    parser.add_argument(
        "--match", default="", help="only the cases whose env, filter or label contain this"
    )
    args = parser.parse_args()
    selected = [c for c in cases() if args.match in f"{c.env} {c.filter} {c.label}"]
    jobs = [
        (case, policy, args.episodes)
        for case in selected
        for policy in sorted(PENDULUM_POLICIES if case.env == "pendulum" else DOCKING_POLICIES)
    ]
    print(f"{len(jobs)} case × policy runs of {args.episodes} episodes, {args.workers} workers\n")
    print(
        "| env | filter | profile | policy | steps | interventions | violating episodes "
        "| worst φ | infeasible | statement | holds |"
    )
    print("|---|---|---|---|---:|---:|---:|---:|---:|---|---|")
    failures = 0
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        for row in pool.map(run_case, jobs):
            case = row["case"]
            ok = not row["failed"]
            failures += not ok
            holds = "yes" if ok else f"NO (seeds {row['failed'][:5]})"
            print(
                f"| {case.env} | {case.filter} | {case.label} | {row['policy']} | "
                f"{row['steps']} | {row['interventions']} | "
                f"{row['violating_episodes']}/{row['episodes']} | {row['worst']:.2e} | "
                f"{row['infeasible']} | {case.statement} | {holds} |",
                flush=True,
            )
    print(f"\n{len(jobs) - failures}/{len(jobs)} statements hold; {time.perf_counter() - t0:.0f} s")
    sys.exit(1 if failures else 0)


if __name__ == "__main__":
    main()
