"""Bad input through the real command line: one line on stderr, exit 2 (130 for Ctrl-C).

In-process calls of `rta_ablation.cli.main` cover the messages; two subprocess tests send a
real SIGINT to `train` and to a 2-worker `run`.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from rta_ablation import cli

TRAIN = ["train", "--env", "pendulum", "--algo", "ppo", "--config", "baseline"]


def _one_line_error(capsys: pytest.CaptureFixture[str], argv: list[str], code: int = 2) -> str:
    assert cli.main(argv) == code
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


@pytest.mark.parametrize("seed", ["-1", "4294967296"])
def test_train_seed_out_of_range(capsys: pytest.CaptureFixture[str], tmp_path: Path, seed: str):
    line = _one_line_error(capsys, [*TRAIN, "--seed", seed, "--out", str(tmp_path)])
    assert line.startswith("rta-ablate train: error: run: seed must be an integer in [0, 2**32")
    assert line.endswith(f"got {seed}")
    assert not any(tmp_path.iterdir())


def _grid(tmp_path: Path, seeds: str) -> Path:
    path = tmp_path / "grid.yaml"
    path.write_text(
        f"name: g\nseeds: {seeds}\nblocks:\n"
        "  - {env: pendulum, algo: ppo, rta: implicit_simplex, config: baseline}\n",
        encoding="utf-8",
    )
    return path


def test_grid_seed_out_of_range(capsys: pytest.CaptureFixture[str], tmp_path: Path):
    grid = _grid(tmp_path, "[1, 4294967296]")
    line = _one_line_error(capsys, ["run", str(grid), "--dry-run"])
    assert "seeds" in line and "[0, 2**32 - 1]" in line and "4294967296" in line
    assert _one_line_error(capsys, ["run", str(_grid(tmp_path, "[-3]")), "--dry-run"])
    # The largest valid seed passes.
    assert cli.main(["run", str(_grid(tmp_path, "[4294967295]")), "--dry-run"]) == 0


def test_grid_file_that_is_a_folder_binary_or_unreadable(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
):
    line = _one_line_error(capsys, ["run", str(tmp_path), "--dry-run"])
    assert line.endswith("is a folder; expected a grid YAML file (see configs/)")
    picture = tmp_path / "picture.png"
    picture.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe")
    line = _one_line_error(capsys, ["run", str(picture), "--dry-run"])
    assert "not a text file" in line
    nul = tmp_path / "nul.yaml"
    nul.write_bytes(b"name: g\x00\n")
    assert "a binary file" in _one_line_error(capsys, ["run", str(nul), "--dry-run"])
    assert "no such grid file" in _one_line_error(
        capsys, ["run", str(tmp_path / "absent.yaml"), "--dry-run"]
    )
    if os.geteuid() != 0:  # root reads every file
        locked = _grid(tmp_path, "[1]")
        locked.chmod(0)
        assert "cannot be read" in _one_line_error(capsys, ["run", str(locked), "--dry-run"])


def test_unexpected_errors_are_one_line_and_verbose_shows_the_traceback(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, tmp_path: Path
):
    import rta_ablation.experiment.cli as grid_cli

    def broken(*args: object, **kwargs: object) -> None:
        raise ZeroDivisionError("division by zero")

    monkeypatch.setattr(grid_cli, "plan_grid", broken)
    grid = _grid(tmp_path, "[1]")
    line = _one_line_error(capsys, ["run", str(grid), "--dry-run"], code=1)
    assert line == (
        "rta-ablate run: unexpected ZeroDivisionError: division by zero "
        "(run with -v for the traceback)"
    )
    with pytest.raises(ZeroDivisionError):
        cli.main(["-v", "run", str(grid), "--dry-run"])


def test_keyboard_interrupt_in_process(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, tmp_path: Path
):
    import rta_ablation.training.cli as training_cli

    def interrupted(spec: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(training_cli, "train", interrupted)
    line = _one_line_error(capsys, [*TRAIN, "--seed", "1", "--out", str(tmp_path)], code=130)
    assert line.startswith("rta-ablate train: interrupted: the unfinished run was not kept")


def test_an_interrupt_inside_exec_still_exits_130(tmp_path: Path):
    # Ctrl-C landing in code run by `exec` of a string (dataclasses, lazy imports) made
    # `python -m rta_ablation.cli` end by SIGINT after the handled interrupt (-2, not 130).
    (tmp_path / "interrupted.py").write_text(
        "import sys\n"
        "import rta_ablation.training.cli as training_cli\n"
        "from rta_ablation.cli import main\n"
        "training_cli.train = lambda spec: exec('raise KeyboardInterrupt')\n"
        "if __name__ == '__main__':\n"
        f"    sys.exit(main({[*TRAIN, '--seed', '1', '--out', str(tmp_path / 'runs')]!r}))\n"
    )
    done = subprocess.run(  # -m, as the subprocess tests below and the CLI's users run it
        [sys.executable, "-m", "interrupted"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 130, done.stderr
    assert done.stderr.strip().splitlines()[-1].startswith("rta-ablate train: interrupted:")


def _start(argv: list[str], cwd: Path) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen(
        [sys.executable, "-m", "rta_ablation.cli", *argv],
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, as a terminal's job
        # A shell's background jobs inherit SIGINT ignored, and Python then installs no
        # KeyboardInterrupt handler: give the command the disposition a terminal gives it.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )


def _interrupt_when(
    proc: subprocess.Popen[str], ready: Callable[[], bool], sigterm: bool = False
) -> tuple[str, str]:
    deadline = time.monotonic() + 600
    try:
        while not ready():
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the command never got going"
            time.sleep(0.2)
        time.sleep(1.0)
        if sigterm:  # `kill PID`, or a batch scheduler's time limit: the command alone
            os.kill(proc.pid, signal.SIGTERM)
        else:
            os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal does
        out, err = proc.communicate(timeout=180)
    finally:
        # A failed test leaves no training behind, nor workers that outlived their runner.
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        if proc.poll() is None:
            proc.communicate()
    assert proc.returncode == 130, err
    return out, err


def test_ctrl_c_during_train_prints_one_line_and_keeps_nothing(tmp_path: Path):
    out_dir = tmp_path / "runs"
    argv = [*TRAIN, "--rta", "implicit_simplex", "--seed", "1", "--out", str(out_dir)]
    proc = _start([*argv, "--total-steps", "10000000"], tmp_path)
    # The run's temporary folder exists once training has begun.
    _, err = _interrupt_when(proc, lambda: out_dir.is_dir() and any(out_dir.iterdir()))
    assert "Traceback" not in err
    assert err.strip().splitlines()[-1].startswith("rta-ablate train: interrupted:")
    assert not [p for p in out_dir.iterdir() if not p.name.startswith(".")]


@pytest.mark.parametrize("sigterm", [False, True], ids=["ctrl-c", "sigterm"])
def test_ctrl_c_during_a_two_worker_grid_stops_the_workers(tmp_path: Path, sigterm: bool):
    grid = tmp_path / "grid.yaml"
    grid.write_text(
        "name: g\nseeds: [1, 2, 3]\noverrides: {total_timesteps: 10000000}\nblocks:\n"
        "  - {env: pendulum, algo: ppo, rta: implicit_simplex, config: baseline}\n",
        encoding="utf-8",
    )
    results = tmp_path / "results"
    proc = _start(["run", str(grid), "--workers", "2", "--results", str(results)], tmp_path)
    locks = results / "locks"
    _, err = _interrupt_when(
        proc, lambda: locks.is_dir() and len(list(locks.glob("*.lock"))) == 2, sigterm
    )
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    assert last.startswith("rta-ablate run: interrupted: 0 of 3 trainings finished and kept")
    assert last.endswith("the unfinished ones start again when the same command is re-run")
    # The workers are gone: their locks are stale (a re-run takes them over).
    from rta_ablation.experiment.store import TrainingLock

    holders = [TrainingLock(results, p.stem).read() for p in locks.glob("*.lock")]
    assert holders and all(h is not None and not h.alive() for h in holders)


def test_unknown_rta_profile_is_refused_before_training(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
):
    argv = [*TRAIN, "--seed", "1", "--rta-profile", "xx", "--out", str(tmp_path)]
    line = _one_line_error(capsys, argv)
    assert (
        line
        == "rta-ablate train: error: run: rta_profile must be one of ['paper', 'act3'], got 'xx'"
    )


def test_status_of_a_missing_folder(capsys: pytest.CaptureFixture[str], tmp_path: Path):
    line = _one_line_error(capsys, ["status", str(tmp_path / "nowhere")])
    assert line == f"rta-ablate status: error: {tmp_path / 'nowhere'}: no such results folder"


def test_ray_backend_without_ray_names_the_install(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` now raises ImportError
    grid = _grid(tmp_path, "[1]")
    argv = ["run", str(grid), "--results", str(tmp_path / "r"), "--backend", "ray"]
    line = _one_line_error(capsys, argv)
    assert line == "rta-ablate run: error: --backend ray needs Ray: pip install 'rta-ablation[ray]'"
