"""Checkpoints: a training killed with SIGKILL and resumed equals an uninterrupted one."""

from __future__ import annotations

import io
import json
import os
import pickle
import subprocess
import sys
from pathlib import Path
from typing import Any

import cloudpickle
import numpy as np
import pytest
import torch as th

from rta_ablation.training import RunSpec, checkpoint, resolve_config, train
from rta_ablation.training.algorithms import load_model
from rta_ablation.training.config import run_id
from rta_ablation.training.run import RunExistsError
from rta_ablation.training.run_folder import load_run_config
from tests.training.helpers import COUNTING

ROOT = Path(__file__).resolve().parents[2]
TINY_DOCKING = {"max_steps": 60}
SAC = {
    "env": "docking2d",
    "algo": "sac",
    "rta": "implicit_asif",
    "config": "rta_corrected_action",  # the buffer's actions are rewritten
    "seed": 4,
    "overrides": {
        "total_timesteps": 900,
        "checkpoint_every": 200,
        "sac.net_arch": [16],
        "sac.batch_size": 16,
        "sac.buffer_size": 600,
        "sac.start_steps": 100,
        "sac.train_freq": 25,
        "sac.gradient_steps": 5,
        "evaluation.every": 300,
        "evaluation.episodes": 2,
        "evaluation.final_episodes": 3,
        "env_overrides": TINY_DOCKING,
    },
}
PPO = {
    "env": "docking2d",
    "algo": "ppo",
    "rta": COUNTING,  # a filter whose actions depend on every call it made before
    "config": "rta_corrected_action",  # the rollout's log probabilities are rewritten
    "seed": 6,
    "overrides": {
        "total_timesteps": 640,
        "checkpoint_every": 128,
        "ppo.n_steps": 64,
        "ppo.n_epochs": 2,
        "ppo.net_arch_pi": [8],
        "ppo.net_arch_vf": [8],
        "evaluation.every": 192,
        "evaluation.episodes": 2,
        "evaluation.final_episodes": 3,
        "env_overrides": TINY_DOCKING,
    },
}


def _drive(spec: dict[str, Any], out: Path, kill: str = "") -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "tests.training.checkpoint_driver",
            json.dumps(spec),
            str(out),
            kill,
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )


def _run_dir(out: Path) -> Path:
    (found,) = [p for p in out.iterdir() if not p.name.startswith(".")]
    return found


def _assert_same_run(a: Path, b: Path) -> None:
    for name in ("train_eval.csv", "final_eval.csv"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    config = load_run_config(a)
    left, right = load_model(config, a / "model.zip"), load_model(config, b / "model.zip")
    for x, y in zip(
        left.policy.state_dict().values(), right.policy.state_dict().values(), strict=True
    ):
        assert th.equal(x, y)
    optimizers = ["actor", "critic"] if config.algo == "sac" else ["policy"]
    for owner in optimizers:
        sa = getattr(left, owner).optimizer.state_dict()["state"]
        sb = getattr(right, owner).optimizer.state_dict()["state"]
        for key in sa:
            for part in sa[key]:
                assert th.equal(th.as_tensor(sa[key][part]), th.as_tensor(sb[key][part]))
    assert left.num_timesteps == right.num_timesteps


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    out = {}
    for name, spec in (("sac", SAC), ("ppo", PPO)):
        folder = tmp_path_factory.mktemp(f"whole-{name}")
        done = _drive(spec, folder)
        assert done.returncode == 0, done.stderr
        summary = json.loads(done.stdout.strip().splitlines()[-1])
        assert summary["written"] >= 4 and summary["resumed_at"] == []
        out[name] = _run_dir(folder)
    return out


@pytest.mark.parametrize(
    ("name", "kill", "resumed_at"),
    [
        ("sac", "write:2", 400),  # after its second checkpoint
        ("sac", "eval:3:40", 400),  # inside the periodic evaluation at step 600
        ("ppo", "write:2", 256),
        ("ppo", "final", 640),  # in the final evaluation: the end-of-training checkpoint
    ],
)
def test_a_killed_training_resumes_to_the_uninterrupted_run(
    tmp_path: Path, uninterrupted: dict[str, Path], name: str, kill: str, resumed_at: int
) -> None:
    spec = SAC if name == "sac" else PPO
    killed = _drive(spec, tmp_path, kill)
    assert killed.returncode == -9, killed.stderr
    (partial,) = [p for p in tmp_path.iterdir() if ".partial-" in p.name]
    header = checkpoint.read_header(partial / checkpoint.CHECKPOINT_FILE)
    assert header.steps == resumed_at
    resumed = _drive(spec, tmp_path)
    assert resumed.returncode == 0, resumed.stderr
    assert json.loads(resumed.stdout.strip().splitlines()[-1])["resumed_at"] == [resumed_at]
    run = _run_dir(tmp_path)
    assert not (run / checkpoint.CHECKPOINT_FILE).exists()
    assert not [p for p in tmp_path.iterdir() if ".partial-" in p.name]
    _assert_same_run(uninterrupted[name], run)


def _killed_partial(tmp_path: Path) -> Path:
    killed = _drive(PPO, tmp_path, "write:2")
    assert killed.returncode == -9, killed.stderr
    (partial,) = [p for p in tmp_path.iterdir() if ".partial-" in p.name]
    return partial / checkpoint.CHECKPOINT_FILE


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _flip(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[-10] ^= 0xFF
    path.write_bytes(bytes(data))


def _other_versions(path: Path) -> None:
    magic, header, payload = path.read_bytes().split(b"\n", 2)
    data = json.loads(header)
    data["versions"]["torch"] = "0.0.1"
    path.write_bytes(magic + b"\n" + json.dumps(data).encode() + b"\n" + payload)


def _other_runs(path: Path) -> None:
    magic, header, payload = path.read_bytes().split(b"\n", 2)
    data = json.loads(header)
    data["run_ids"] = ["000000000000"]
    path.write_bytes(magic + b"\n" + json.dumps(data).encode() + b"\n" + payload)


@pytest.mark.parametrize(
    ("damage", "said"),
    [
        (_truncate, "truncated"),
        (_flip, "corrupted"),
        (_other_versions, "other package versions (torch"),
        (_other_runs, "other runs"),
    ],
)
def test_a_bad_checkpoint_is_named_and_the_run_starts_again(
    tmp_path: Path, uninterrupted: dict[str, Path], damage: Any, said: str
) -> None:
    damage(_killed_partial(tmp_path))
    again = _drive(PPO, tmp_path)
    assert again.returncode == 0, again.stderr
    assert said in again.stderr
    assert json.loads(again.stdout.strip().splitlines()[-1])["resumed_at"] == []
    _assert_same_run(uninterrupted["ppo"], _run_dir(tmp_path))


def test_a_failed_training_keeps_its_checkpoint_and_resumes_from_it(
    tmp_path: Path, uninterrupted: dict[str, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    # A fault (here: after the second checkpoint) leaves the folder and its checkpoint,
    # released by the process that failed, for the same command to resume from.
    original = checkpoint.write
    written = {"n": 0}

    def write(*a: Any, **k: Any) -> bool:
        ok = original(*a, **k)
        written["n"] += 1
        if written["n"] == 2:
            raise RuntimeError("a fault after the second checkpoint")
        return ok

    monkeypatch.setattr(checkpoint, "write", write)
    with pytest.raises(RuntimeError, match="a fault after"):
        train(RunSpec(out_dir=tmp_path, **PPO))
    (partial,) = [p for p in tmp_path.iterdir() if ".partial-" in p.name]
    assert checkpoint.read_header(partial / checkpoint.CHECKPOINT_FILE).steps == 256
    assert not (partial / checkpoint.OWNER_FILE).exists()
    resumed = _drive(PPO, tmp_path)
    assert resumed.returncode == 0, resumed.stderr
    assert json.loads(resumed.stdout.strip().splitlines()[-1])["resumed_at"] == [256]
    _assert_same_run(uninterrupted["ppo"], _run_dir(tmp_path))


def test_a_failure_before_the_first_checkpoint_leaves_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def fail(*a: Any, **k: Any) -> bool:
        raise RuntimeError("a fault before any checkpoint")

    monkeypatch.setattr(checkpoint, "write", fail)
    with pytest.raises(RuntimeError, match="a fault before"):
        train(RunSpec(out_dir=tmp_path, **PPO))
    assert not list(tmp_path.iterdir())


def test_an_evaluator_from_an_older_checkpoint_gets_the_newer_settings() -> None:
    # Checkpoints written before `vectorised` and `forward` existed load with the values
    # that give that code's rows; the vector forms (a cache) are never pickled.
    from rta_ablation.training.evaluation import Evaluator

    config, _ = resolve_config(RunSpec(**SAC))
    evaluator = Evaluator.for_runs([config])
    evaluator._vector[(0,)] = object()
    state = evaluator.__getstate__()
    assert "_vector" not in state
    old = {k: v for k, v in state.items() if k not in ("vectorised", "forward")}
    revived = Evaluator.__new__(Evaluator)
    revived.__setstate__(old)
    assert revived.vectorised is True and revived.forward == "per_row"
    assert revived._vector == {}
    again = pickle.loads(cloudpickle.dumps(evaluator))  # as checkpoints pickle
    assert again._vector == {} and again.forward == evaluator.forward


def test_a_full_disk_keeps_the_last_checkpoint_and_the_training_goes_on(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    real = os.replace
    calls = {"n": 0}

    def replace(src: Any, dst: Any) -> None:
        if str(dst).endswith(checkpoint.CHECKPOINT_FILE):
            calls["n"] += 1
            if calls["n"] == 2:
                raise OSError(28, "No space left on device")
        real(src, dst)

    monkeypatch.setattr(checkpoint.os, "replace", replace)
    spec = {**PPO, "overrides": {**PPO["overrides"], "total_timesteps": 320}}
    result = train(RunSpec(out_dir=tmp_path, **spec))
    assert "No space left on device" in caplog.text
    assert result.provenance.checkpoints["written"] == calls["n"] - 1
    assert not list(tmp_path.glob(".*"))


def test_the_setting_is_recorded_and_leaves_the_run_id_alone(tmp_path: Path) -> None:
    spec = RunSpec(**{**PPO, "overrides": {**PPO["overrides"], "checkpoint_every": 0}})
    config, _ = resolve_config(spec)
    other, _ = resolve_config(RunSpec(**PPO))
    assert config.checkpoint_every == 0 and other.checkpoint_every == 128
    assert run_id(config) == run_id(other)
    default, _ = resolve_config(RunSpec(env="pendulum", algo="ppo", config="baseline", seed=1))
    assert default.checkpoint_every == 100_000
    short = {**PPO["overrides"], "total_timesteps": 128, "checkpoint_every": 0}
    result = train(RunSpec(out_dir=tmp_path, **{**PPO, "overrides": short}))
    assert "checkpoint_every: 0" in (result.run_dir / "config.yaml").read_text()
    assert result.provenance.checkpoints == {"checkpoint_every": 0}
    with pytest.raises(RunExistsError):  # a finished run is never touched
        train(RunSpec(out_dir=tmp_path, **{**PPO, "overrides": short}))


def test_a_partial_folder_of_a_live_process_is_left_alone(tmp_path: Path) -> None:
    config, _ = resolve_config(RunSpec(**PPO))
    run_dir = tmp_path / config.run_name
    busy = tmp_path / f".{run_dir.name}.partial-busy"
    busy.mkdir()
    (busy / checkpoint.OWNER_FILE).write_text(
        json.dumps({"host": os.uname().nodename, "pid": os.getppid(), "since": 0})
    )
    tmps, resume = checkpoint.take_up_partials([run_dir], [run_id(config)], take_over=False)
    assert busy.is_dir() and resume is None and tmps[0] != busy
    tmps, _ = checkpoint.take_up_partials([run_dir], [run_id(config)], take_over=True)
    assert not busy.exists()


def test_an_asif_pickles_with_its_solver_state() -> None:
    # The QP's warm start changes the iterations of later solves; the pickled filter
    # replays its solves, so it goes on exactly as the original does (a fresh one does not).
    from rta_ablation import rta
    from rta_ablation.envs import make_env

    env = make_env("docking2d")
    rng = np.random.default_rng(0)

    def near() -> np.ndarray:
        d, angle = rng.uniform(30, 140), rng.uniform(0, 2 * np.pi)
        position = d * np.array([np.cos(angle), np.sin(angle)])
        return np.concatenate([position, -position / d * rng.uniform(0.2, 0.5)])

    states = [near() for _ in range(400)]
    actions = [rng.uniform(-1, 1, 2) for _ in range(400)]
    original = rta.make("implicit_asif", env)
    original.projection_shortcut = False  # every active case through OSQP
    for s, u in zip(states[:200], actions[:200], strict=True):
        original.filter(s, u)
    assert original.qp.solves > 50
    import cloudpickle

    copy = pickle.loads(cloudpickle.dumps(original))
    fresh = rta.make("implicit_asif", env)
    fresh.projection_shortcut = False

    def iterations(f: Any) -> list[int]:
        out = []
        for s, u in zip(states[200:], actions[200:], strict=True):
            before = f.qp.solves
            f.filter(s, u)
            if f.qp.solves > before:
                out.append(int(f.qp._ext.info.iter))
        return out

    mine = iterations(original)
    assert iterations(copy) == mine
    assert iterations(fresh) != mine


def test_a_checkpoint_naming_the_old_rta_modules_still_loads() -> None:
    # Checkpoints written before BoxQP, CapScreen, TrajectoryRowKernel and the closed loops
    # moved out of rta.asif and rta.simplex name those modules; they resume unchanged.
    import cloudpickle

    from rta_ablation import rta
    from rta_ablation.envs import make_env

    docking, pendulum = make_env("docking2d"), make_env("pendulum")
    filters = [rta.make(name, pendulum) for name in ("implicit_simplex", "implicit_asif")]
    filters.append(rta.make("implicit_asif", docking))
    scales = [np.array([1.0, 5.0]), np.array([1.0, 5.0]), np.array([100.0, 100.0, 1.0, 1.0])]
    # Protocol 2 names a class as "module\nname\n", so the old names can be written in.
    data = cloudpickle.dumps(filters, protocol=2)
    for (old, name), new in checkpoint._MOVED.items():
        moved = f"{new}\n{name}\n".encode()
        assert moved in data
        data = data.replace(moved, f"{old}\n{name}\n".encode())
    with pytest.raises(AttributeError):
        pickle.loads(data)
    loaded = checkpoint._Unpickler(io.BytesIO(data), None).load()
    rng = np.random.default_rng(3)
    for original, copy, scale in zip(filters, loaded, scales, strict=True):
        assert type(copy) is type(original)
        for _ in range(50):
            s = scale * rng.uniform(-1, 1, scale.shape[0])
            u = rng.uniform(-2, 2, original.model.action_dim)
            np.testing.assert_array_equal(
                copy.filter(s, u).u_actual, original.filter(s, u).u_actual
            )
