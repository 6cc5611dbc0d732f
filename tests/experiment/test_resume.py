"""A grid killed mid-training resumes each training from its checkpoint: locally with two
workers, and on a local Ray cluster whose worker is killed (Ray runs the task again)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch as th

from rta_ablation.training import checkpoint
from rta_ablation.training.algorithms import load_model
from rta_ablation.training.run_folder import load_run_config

ROOT = Path(__file__).resolve().parents[2]
GRID = """
name: resume_test
preset: sb3
seeds: [11, 12]
overrides:
  total_timesteps: 4480
  checkpoint_every: 640
  ppo.n_steps: 64
  ppo.n_epochs: 2
  ppo.net_arch_pi: [8]
  ppo.net_arch_vf: [8]
  evaluation.every: 1280
  evaluation.episodes: 2
  evaluation.final_episodes: 2
  env_overrides: {max_steps: 60}
blocks:
  - env: docking2d
    algo: ppo
    rta: implicit_asif
    config: rta_punishment
"""


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "rta_ablation.cli", *args]


def _runs(results: Path) -> dict[str, Path]:
    return {p.name: p for p in (results / "runs").iterdir() if not p.name.startswith(".")}


def _checkpoint_steps(results: Path) -> list[int]:
    steps = []
    for path in (results / "runs").glob(f".*.partial-*/{checkpoint.CHECKPOINT_FILE}"):
        try:
            steps.append(checkpoint.read_header(path).steps)
        except checkpoint.CheckpointError:
            pass
    return steps


def _checkpointed_locks(results: Path, steps: int) -> list[Path]:
    """The locks of the running trainings with a checkpoint at `steps` or later."""
    locks = []
    for path in (results / "runs").glob(f".*.partial-*/{checkpoint.CHECKPOINT_FILE}"):
        try:
            if checkpoint.read_header(path).steps < steps:
                continue
        except checkpoint.CheckpointError:
            continue
        key = path.parent.name.rsplit(".partial-", 1)[0].rsplit("-", 1)[1]
        lock = results / "locks" / f"{key}.lock"
        if lock.exists():
            locks.append(lock)
    return locks


def _wait(condition, what: str, timeout: float = 300.0) -> None:  # type: ignore[no-untyped-def]
    end = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.1)


def _assert_same_runs(a: Path, b: Path) -> None:
    left, right = _runs(a), _runs(b)
    assert sorted(left) == sorted(right) and len(left) == 2
    for name in left:
        for table in ("train_eval.csv", "final_eval.csv"):
            assert (left[name] / table).read_bytes() == (right[name] / table).read_bytes()
        config = load_run_config(left[name])
        x = load_model(config, left[name] / "model.zip").policy.state_dict()
        y = load_model(config, right[name] / "model.zip").policy.state_dict()
        assert all(th.equal(x[k], y[k]) for k in x)


@pytest.fixture(scope="module")
def grid(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The grid file and its uninterrupted results (2 local workers)."""
    folder = tmp_path_factory.mktemp("resume-grid")
    path = folder / "grid.yaml"
    path.write_text(GRID)
    whole = folder / "whole"
    done = subprocess.run(
        _cli("run", str(path), "--workers", "2", "--results", str(whole)),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert done.returncode == 0, done.stderr
    for run in _runs(whole).values():
        record = json.loads((run / "provenance.json").read_text())
        assert record["checkpoints"]["written"] == 7  # 6 during training, 1 at its end
    return path, whole


def test_a_killed_grid_resumes_each_training_from_its_checkpoint(
    tmp_path: Path, grid: tuple[Path, Path]
) -> None:
    path, whole = grid
    results = tmp_path / "killed"
    proc = subprocess.Popen(
        _cli("run", str(path), "--workers", "2", "--results", str(results)),
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        _wait(
            lambda: sum(s >= 1280 for s in _checkpoint_steps(results)) == 2,
            "both trainings' second checkpoint",
        )
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the runner and both workers
        proc.wait()
    status = subprocess.run(
        _cli("status", str(results)), cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert status.stdout.count("checkpoint at step") == 2, status.stdout
    again = subprocess.run(
        _cli("run", str(path), "--workers", "2", "--results", str(results)),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert again.returncode == 0, again.stderr
    for run in _runs(results).values():
        resumed = json.loads((run / "provenance.json").read_text())["checkpoints"]["resumed_at"]
        assert len(resumed) == 1 and resumed[0] >= 1280
    _assert_same_runs(whole, results)
    from rta_ablation.experiment.store import collect_runs

    runs = collect_runs(results)
    assert len(runs) == 2 and (runs["steps_per_s"] > 0).all()
    assert all(int(r) >= 1280 for r in runs["resumed_at"])


def test_ray_fills_the_cluster_and_retries_a_killed_worker_from_its_checkpoint(
    tmp_path: Path, grid: tuple[Path, Path]
) -> None:
    pytest.importorskip("ray")
    path, whole = grid
    results = tmp_path / "ray"
    log = tmp_path / "ray.log"
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    with log.open("w") as handle:
        proc = subprocess.Popen(
            _cli("run", str(path), "--backend", "ray", "--results", str(results)),
            cwd=ROOT,
            stdout=handle,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            env=env,
        )
    try:
        # No --workers: both trainings run at once on the cluster's 2 CPUs.
        _wait(lambda: "2 running" in log.read_text(), "both trainings running", 300)
        # The worker killed is one whose training has checkpointed (the other may still be
        # starting on a loaded machine, and would then rightly start over).
        _wait(lambda: _checkpointed_locks(results, 1280), "a second checkpoint")
        lock = _checkpointed_locks(results, 1280)[0]
        pid = int(json.loads(lock.read_text())["pid"])
        os.kill(pid, signal.SIGKILL)  # the Ray worker training it
        assert proc.wait(timeout=900) == 0, log.read_text()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    resumed = [
        json.loads((run / "provenance.json").read_text())["checkpoints"]["resumed_at"]
        for run in _runs(results).values()
    ]
    assert sorted(len(r) for r in resumed) == [0, 1]
    _assert_same_runs(whole, results)


def test_a_lock_of_another_host_is_stale_once_its_heartbeat_stops(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from rta_ablation.experiment import store

    lock = store.TrainingLock(tmp_path, "t1")
    lock.path.parent.mkdir(parents=True)
    lock.path.write_text(json.dumps({"host": "node-lost", "pid": 1, "since": 0.0}))
    assert not lock.acquire()  # just touched: a live holder on another node
    old = time.time() - store.LOCK_STALE_AFTER - 5
    os.utime(lock.path, (old, old))
    monkeypatch.setattr(store, "LOCK_HEARTBEAT", 0.05)
    assert lock.acquire()  # untouched for too long: the node is gone
    try:
        stamp = lock.path.stat().st_mtime
        os.utime(lock.path, (stamp - 100, stamp - 100))
        _wait(lambda: lock.path.stat().st_mtime > stamp - 50, "a heartbeat", 10)
    finally:
        lock.release()
    assert not lock.path.exists()
