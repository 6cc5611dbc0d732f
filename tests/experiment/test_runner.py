"""The grid runner: resume after SIGKILL, two runners on one folder, Ray, status, collect."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import yaml

from rta_ablation.experiment.grid import load_grid, plan_grid
from rta_ablation.experiment.runner import execute_training, run_grid
from rta_ablation.experiment.store import (
    TrainingLock,
    collect,
    failures,
    finished_runs,
    is_done,
    partial_folders,
    runs_dir,
)


def _runner(grid: Path, results: Path, *extra: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "rta_ablation.cli",
            "run",
            str(grid),
            "--results",
            str(results),
            *extra,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def _trained(stdout: str) -> int:
    match = re.search(r"(\d+) trained, (\d+) already done, (\d+) failed", stdout)
    assert match, stdout
    return int(match.group(1))


def _check_complete(grid: Path, results: Path) -> None:
    plan = plan_grid(load_grid(grid), results)
    assert all(is_done(runs_dir(results) / a.folder) for a in plan.agents)
    assert sorted(p.name for p in finished_runs(results)) == sorted(a.folder for a in plan.agents)
    assert partial_folders(results) == []
    assert failures(results) == []
    assert list((results / "locks").glob("*.lock")) == []


def test_a_killed_runner_resumes_and_runs_everything_exactly_once(
    tiny_grid: Path, tmp_path: Path
) -> None:
    # Trainings long enough (16 rollouts each) that the kill lands mid-grid on a fast
    # machine too: with the tiny grid's 2 rollouts, a fast core finished all four
    # trainings between two polls.
    grid = yaml.safe_load(tiny_grid.read_text(encoding="utf-8"))
    grid["overrides"].update({"total_timesteps": 512, "evaluation.every": 512})
    tiny_grid.write_text(yaml.safe_dump(grid), encoding="utf-8")
    results = tmp_path / "results"
    proc = _runner(tiny_grid, results)
    deadline = time.monotonic() + 240
    while not list(finished_runs(results)):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "no run finished in time"
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)  # the whole process group, as a power loss would
    proc.wait()
    done_before = {
        p.name: json.loads((p / "provenance.json").read_text())["started"]
        for p in finished_runs(results)
    }
    assert 0 < len(done_before) < 6

    again = _runner(tiny_grid, results)
    out, err = again.communicate(timeout=300)
    assert again.returncode == 0, err
    _check_complete(tiny_grid, results)
    # Finished runs were neither redone nor overwritten.
    for name, started in done_before.items():
        assert (
            json.loads((runs_dir(results) / name / "provenance.json").read_text())["started"]
            == started
        )
    plan = plan_grid(load_grid(tiny_grid), results)
    finished_trainings = {a.training_id for a in plan.agents if a.folder in done_before}
    assert _trained(out) == len(plan.trainings) - len(finished_trainings)


def test_two_runners_on_one_folder_never_run_a_training_twice(
    tiny_grid: Path, tmp_path: Path
) -> None:
    results = tmp_path / "results"
    first, second = _runner(tiny_grid, results), _runner(tiny_grid, results)
    out1, err1 = first.communicate(timeout=300)
    out2, err2 = second.communicate(timeout=300)
    assert first.returncode == 0 and second.returncode == 0, (err1, err2)
    _check_complete(tiny_grid, results)
    assert _trained(out1) + _trained(out2) == 4
    # The agents of each training carry its one start time (a training run twice would
    # leave its agents two). Start times of different trainings may coincide: the two
    # runners step in lockstep on two cores, to the microsecond at times.
    plan = plan_grid(load_grid(tiny_grid), results)
    started: dict[str, set[str]] = {}
    for agent in plan.agents:
        record = json.loads((runs_dir(results) / agent.folder / "provenance.json").read_text())
        started.setdefault(agent.training_id, set()).add(record["started"])
    assert len(started) == 4 and all(len(times) == 1 for times in started.values())


def test_a_failing_training_is_recorded_and_the_grid_goes_on(
    tiny_grid: Path, tmp_path: Path, monkeypatch
) -> None:
    plan = plan_grid(load_grid(tiny_grid), tmp_path / "results")
    import rta_ablation.training.run as run_module

    def boom(configs, run_dirs, **_):
        raise RuntimeError("diverged")

    monkeypatch.setattr(run_module, "train_shared", boom)
    assert execute_training(plan.trainings[0], plan.results_dir) == "failed"
    record = failures(plan.results_dir)[0]
    assert record["error"] == "RuntimeError: diverged" and "Traceback" in record["traceback"]
    assert list((plan.results_dir / "locks").glob("*.lock")) == []


def test_a_stale_lock_is_taken_over_but_a_live_one_is_not(tmp_path: Path) -> None:
    live = TrainingLock(tmp_path, "abc")
    assert live.acquire()
    assert not TrainingLock(tmp_path, "abc").acquire()
    live.release()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    lock_file = tmp_path / "locks" / "abc.lock"
    lock_file.write_text(
        json.dumps({"host": os.uname().nodename, "pid": dead.pid, "since": time.time()})
    )
    taker = TrainingLock(tmp_path, "abc")
    assert taker.acquire()
    assert json.loads(lock_file.read_text())["pid"] == os.getpid()
    taker.release()


def test_ray_backend_writes_the_same_layout(tiny_grid: Path, tmp_path: Path) -> None:
    ray = pytest.importorskip("ray", reason="Ray is part of the dev install; see pyproject")
    results = tmp_path / "results"
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        outcome = run_grid(
            plan_grid(load_grid(tiny_grid), results), workers=2, backend="ray", poll=0.5
        )
    finally:
        ray.shutdown()
    assert (outcome.done, outcome.failed) == (4, 0)
    _check_complete(tiny_grid, results)


def test_status_and_collect(tiny_grid: Path, tmp_path: Path, capsys) -> None:
    from rta_ablation.cli import main

    results = tmp_path / "results"
    assert main(["run", str(tiny_grid), "--results", str(results), "--workers", "2"]) == 0
    assert main(["status", str(results)]) == 0
    assert "6/6 agents finished" in capsys.readouterr().out
    table = collect(results)
    for column in (
        "env",
        "algo",
        "rta",
        "config",
        "seed",
        "phase",
        "timestep",
        "eval_rta",
        "episode",
        "return",
        "length",
        "success",
        "interventions",
        "violations",
        "correction",
    ):
        assert column in table.columns
    assert set(table["phase"]) == {"train", "final"}
    assert set(table["rta"]) == {"implicit_simplex", "explicit_simplex", "implicit_asif"}
    # 6 agents x (1 periodic + 1 final evaluation) x (with + without RTA) x 1 episode.
    assert len(table) == 6 * 2 * 2
    # The grid changes one env parameter: the label says so, runs of other tasks never mix.
    assert set(table["variant"]) == {"act3+max_steps=10"}
    # Every run at the paper's punishment level: no level column.
    assert "punishment_scale" not in table.columns
    for out in (tmp_path / "all.csv", tmp_path / "all.parquet", tmp_path / "all.csv.gz"):
        assert main(["collect", str(results), "--out", str(out)]) == 0
        back = pd.read_parquet(out) if out.suffix == ".parquet" else pd.read_csv(out)
        assert len(back) == len(table)
    # A compressed table is byte-stable: collecting again gives the same file.
    first = (tmp_path / "all.csv.gz").read_bytes()
    assert main(["collect", str(results), "--out", str(tmp_path / "again.csv.gz")]) == 0
    assert (tmp_path / "again.csv.gz").read_bytes() == first
    # Several results folders go into one table.
    both = tmp_path / "both.csv"
    assert main(["collect", str(results), str(results), "--out", str(both)]) == 0
    assert len(pd.read_csv(both)) == 2 * len(table)
    # Reading a results folder (collect, report) loads neither torch nor SB3.
    light, runs, report = tmp_path / "light.csv", tmp_path / "runs.csv", tmp_path / "report"
    probe = (
        "import sys\nfrom rta_ablation.cli import main\n"
        f"assert main(['collect', {str(results)!r}, '--out', {str(light)!r}, "
        f"'--runs-out', {str(runs)!r}]) == 0\n"
        f"assert main(['report', {str(results)!r}, '--out', {str(report)!r}, "
        "'--no-figures', '--reps', '50']) == 0\n"
        "print('LOADED', sorted(m for m in ('torch', 'stable_baselines3') if m in sys.modules))"
    )
    read = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert read.returncode == 0, read.stderr
    assert "LOADED []" in read.stdout, read.stdout
    assert len(pd.read_csv(light)) == len(table) and len(pd.read_csv(runs)) == 6
    # Running again trains nothing.
    assert main(["run", str(tiny_grid), "--results", str(results)]) == 0
    assert "0 trained, 4 already done" in capsys.readouterr().out


def test_progress_eta_from_the_workers_step_reports(tmp_path: Path) -> None:
    import io

    from rta_ablation.experiment.runner import Progress, progress_path
    from rta_ablation.training.progress import read_progress, write_progress

    plan = plan_grid(
        load_grid(_write_grid(tmp_path, seeds=[1, 2, 3, 4], total=1000)), tmp_path / "r"
    )
    a, b, c, d = plan.trainings
    (tmp_path / "r" / "locks").mkdir(parents=True)
    # Two running trainings at 10 steps/s, half and a quarter done: 1250 steps left. Two
    # queued ones of 1000 steps: 3250 steps at their joint 20 steps/s: 2m42s.
    write_progress(progress_path(tmp_path / "r", a.training_id), 500, 1000, 50.0)
    write_progress(progress_path(tmp_path / "r", b.training_id), 250, 1000, 25.0)
    assert read_progress(progress_path(tmp_path / "r", a.training_id)) == (500, 1000, 50.0)
    stream = io.StringIO()
    progress = Progress(total=4, workers=2, stream=stream, results=tmp_path / "r")
    assert progress.eta() == "?"  # nothing reported, nothing finished
    progress.refresh([a, b], [c, d])
    progress.running = 2
    assert progress.eta() == "2m42s"
    progress.show(force=True)
    assert "2 running (50%, 25%)" in stream.getvalue() and "ETA 2m42s" in stream.getvalue()
    # An unreadable or missing report is skipped, not fatal.
    progress_path(tmp_path / "r", b.training_id).write_text("{not json", encoding="utf-8")
    assert read_progress(progress_path(tmp_path / "r", b.training_id)) is None
    progress.refresh([a, b, c], [d])
    assert list(progress.steps) == [a.training_id]
    # a: 500 steps left at 10/s; b and c, running without a readable report, 1000 each at
    # their mean rate; d: 1000 queued; 3500 steps at 30 steps/s.
    assert progress.eta() == "1m56s"


def _write_grid(tmp_path: Path, seeds: list[int], total: int) -> Path:
    path = tmp_path / "g.yaml"
    path.write_text(
        yaml.safe_dump(
            {
                "name": "g",
                "seeds": seeds,
                "overrides": {"total_timesteps": total},
                "blocks": [
                    {
                        "env": "pendulum",
                        "algo": "ppo",
                        "rta": "implicit_simplex",
                        "config": "baseline",
                    }
                ],
            }
        ),
        encoding="utf-8",
    )
    return path


def test_a_training_reports_its_steps_to_the_progress_file(tiny_grid: Path, tmp_path: Path) -> None:
    from rta_ablation.experiment.runner import progress_path
    from rta_ablation.training.run import train_shared

    plan = plan_grid(load_grid(tiny_grid), tmp_path / "r")
    training = plan.trainings[0]
    report = tmp_path / "progress.json"
    train_shared(
        [a.config for a in training.agents],
        [tmp_path / "runs" / a.folder for a in training.agents],
        progress_file=report,
    )
    from rta_ablation.training.progress import read_progress

    found = read_progress(report)
    assert found is not None
    steps, total, elapsed = found
    assert total == training.agents[0].config.total_timesteps
    assert 0 <= steps < total and elapsed >= 0.0
    # In a grid the worker removes it when the training ends.
    results = tmp_path / "grid"
    execute_training(training, results)
    assert not progress_path(results, training.training_id).exists()


LINE = re.compile(
    r"trainings (\d+)/(\d+) done \((\d+) already\), (\d+) running(?: \(([^)]*)\))?, "
    r"(\d+) locked elsewhere, (\d+) failed"
)


def test_progress_lines_add_up_for_a_grid_with_shared_trainings(tmp_path: Path) -> None:
    import io

    from tests.experiment.conftest import TINY_GRID

    # Budgets of 40 steps on rollouts of 32: PPO trains 64, more than the budget.
    spec = {**TINY_GRID, "overrides": {**TINY_GRID["overrides"], "total_timesteps": 40}}
    path = tmp_path / "g.yaml"
    path.write_text(yaml.safe_dump(spec), encoding="utf-8")
    plan = plan_grid(load_grid(path), tmp_path / "r")
    assert len(plan.trainings) < len(plan.agents)  # the baselines are shared
    stream = io.StringIO()
    outcome = run_grid(plan, workers=2, stream=stream, poll=0.05)
    assert outcome.done == len(plan.trainings)
    lines = [LINE.search(line) for line in stream.getvalue().splitlines()]
    found = [m for m in lines if m is not None]
    assert len(found) >= 2 * len(plan.trainings)  # a line per start and per end, at least
    total = len(plan.trainings)
    for m in found:
        done, of, _, running, shares, _, failed = m.groups()
        assert int(of) == total
        assert int(done) + int(running) + int(failed) <= total
        assert int(running) <= 2
        if shares:
            parts = shares.split(", ")
            assert len(parts) == int(running)
            for part in parts:
                assert part == "starting" or 0 <= int(part.rstrip("%")) <= 100
    last = found[-1].groups()
    assert (int(last[0]), int(last[3]), last[4]) == (total, 0, None)
