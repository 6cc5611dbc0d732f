"""Checkpoints of a running training and exact resume from them.

A checkpoint is one file, `checkpoint.pkl`, in the training's temporary run folder,
replaced atomically (written beside it, flushed to disk, renamed over it). It holds the
whole state the rest of the training depends on, pickled together so that shared objects
stay shared: the SB3 model (policy, optimizers, replay buffer, step counters, last
observation), its training env (the env's state and random generator, the filter's, the
Monitor's), the configuration's callback, the periodic evaluation (its envs and filters,
the rows so far, its schedule), the checkpoint schedule, the global random states (Python,
NumPy, torch) and the wall time so far. SB3's logger is left out (it holds open files) and
a new one is attached on resume.

The file starts with a line naming the format, then a JSON header (format, package
versions, the runs' ids, steps, phase, time, the payload's size and sha256), then the
payload. `read_header` reads the header alone (for `rta-ablate status`); `load` checks the
header against the run being resumed and the payload against its hash, and any mismatch is
a `CheckpointError` with a one-line reason: the run then starts from step 0.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import logging
import os
import pickle
import random
import shutil
import socket
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cloudpickle
import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback

from rta_ablation.training.provenance import installed_versions

logger = logging.getLogger(__name__)

CHECKPOINT_FILE = "checkpoint.pkl"
"""A training's checkpoint, inside its (first) temporary run folder."""
OWNER_FILE = "owner.json"
"""Host and process of the training writing a temporary run folder."""
FORMAT = 1
"""Checkpoint format; another format is never loaded."""
MAGIC = b"rta-ablation checkpoint\n"
TRAINING, TRAINED = "training", "trained"
"""Phases: the checkpoint was taken at a rollout boundary, or after training (before the
final evaluation)."""

_VERSIONED = ("rta-ablation", "torch", "stable-baselines3", "numpy", "gymnasium", "osqp")


class CheckpointError(Exception):
    """A checkpoint that cannot be resumed from (the message says why, in one line)."""


@dataclass(frozen=True)
class CheckpointHeader:
    """What a checkpoint says of itself (its file's JSON header)."""

    format: int
    versions: dict[str, str]
    run_ids: tuple[str, ...]
    steps: int
    total: int
    phase: str
    saved_at: float
    wall_s: float
    payload_bytes: int
    payload_sha256: str


def versions() -> dict[str, str]:
    """Versions of the packages a checkpoint's state depends on."""
    return installed_versions(_VERSIONED)


@dataclass
class TrainingState:
    """Everything a training needs to go on from a checkpoint (pickled as one object).

    Attributes:
        model: the SB3 model (its logger detached while pickled).
        callbacks: the training's callbacks in their order (the configuration's, the
            periodic evaluation, the checkpointer).
        random_states: Python's, NumPy's global and torch's global random states.
        wall_s: wall time of the training so far (s), over every process it ran in.
        started: ISO time the training first started.
    """

    model: BaseAlgorithm
    callbacks: list[BaseCallback]
    random_states: dict[str, Any]
    wall_s: float
    started: str


def random_states() -> dict[str, Any]:
    """The global random states a training draws from."""
    return {
        "python": random.getstate(),
        "numpy": np.random.get_state(),  # noqa: NPY002 (SB3 samples from the global one)
        "torch": torch.get_rng_state(),
    }


def set_random_states(states: dict[str, Any]) -> None:
    """Restore `random_states()`."""
    random.setstate(states["python"])
    np.random.set_state(states["numpy"])  # noqa: NPY002
    torch.set_rng_state(states["torch"])


class _Pickler(cloudpickle.Pickler):
    """Pickles everything but SB3's logger, which stands as a reference to the next one."""

    def __init__(self, file: io.BytesIO, sb3_logger: Any) -> None:
        super().__init__(file, protocol=pickle.HIGHEST_PROTOCOL)
        self.sb3_logger = sb3_logger

    def persistent_id(self, obj: Any) -> str | None:
        return "sb3-logger" if obj is self.sb3_logger and obj is not None else None


_MOVED = {
    ("rta_ablation.rta.asif", "BoxQP"): "rta_ablation.rta.qp",
    ("rta_ablation.rta.asif", "CapScreen"): "rta_ablation.rta.cap_screen",
    ("rta_ablation.rta.asif", "TrajectoryRowKernel"): "rta_ablation.rta.row_kernel",
    ("rta_ablation.rta.simplex", "BoxSet"): "rta_ablation.rta.closed_loop",
    ("rta_ablation.rta.simplex", "LinearClosedLoop"): "rta_ablation.rta.closed_loop",
    ("rta_ablation.rta.simplex", "NonlinearClosedLoop"): "rta_ablation.rta.closed_loop",
}
"""Classes of a filter's state that moved module after checkpoints of this format were first
written: (old module, name) → new module. A pickle names a class by its module, and the
move left the package version the header is checked against unchanged, so without this such
a checkpoint would fail to load and its run start again from step 0."""


class _Unpickler(pickle.Unpickler):
    def __init__(self, file: io.BytesIO, sb3_logger: Any) -> None:
        super().__init__(file)
        self.sb3_logger = sb3_logger

    def persistent_load(self, pid: Any) -> Any:
        if pid == "sb3-logger":
            return self.sb3_logger
        raise pickle.UnpicklingError(f"unknown reference {pid!r}")

    def find_class(self, module: str, name: str) -> Any:
        return super().find_class(_MOVED.get((module, name), module), name)


def dump_state(state: TrainingState) -> bytes:
    """The pickled state (callbacks' rollout locals left out: SB3 sets them anew before
    each use)."""
    saved = [(cb, cb.locals, cb.globals) for cb in state.callbacks]
    for cb in state.callbacks:
        cb.locals, cb.globals = {}, {}
    try:
        buffer = io.BytesIO()
        _Pickler(buffer, state.model.logger if _has_logger(state.model) else None).dump(state)
        return buffer.getvalue()
    finally:
        for cb, loc, glob in saved:
            cb.locals, cb.globals = loc, glob


def _has_logger(model: BaseAlgorithm) -> bool:
    return getattr(model, "_logger", None) is not None


def write(folder: Path, header: CheckpointHeader, payload: bytes) -> bool:
    """Write a checkpoint atomically into `folder`; False (and a warning) when the disk
    refuses it, in which case the previous checkpoint stays."""
    path = folder / CHECKPOINT_FILE
    tmp = folder / f".{CHECKPOINT_FILE}.tmp-{os.getpid()}"
    data = json.dumps(dataclasses.asdict(header), sort_keys=True).encode("utf-8")
    try:
        with tmp.open("wb") as handle:
            handle.write(MAGIC)
            handle.write(data + b"\n")
            handle.write(payload)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
        _fsync_dir(folder)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        logger.warning(
            "checkpoint at step %d not written (%s); kept the previous one", header.steps, exc
        )
        return False
    return True


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def read_header(path: Path) -> CheckpointHeader:
    """The header of the checkpoint file `path`.

    Raises:
        CheckpointError: no such file, or not a checkpoint of a known format.
    """
    try:
        with path.open("rb") as handle:
            magic = handle.readline()
            line = handle.readline()
    except OSError as exc:
        raise CheckpointError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if magic != MAGIC:
        raise CheckpointError(f"{path}: not a checkpoint")
    try:
        data = json.loads(line)
        data["run_ids"] = tuple(data["run_ids"])
        header = CheckpointHeader(**data)
    except (ValueError, TypeError, KeyError):
        raise CheckpointError(f"{path}: unreadable header (written partly?)") from None
    if header.format != FORMAT:
        raise CheckpointError(f"{path}: format {header.format}, this version reads {FORMAT}")
    return header


def load(
    path: Path, run_ids: Sequence[str], sb3_logger: Any
) -> tuple[CheckpointHeader, TrainingState]:
    """The header and state of a checkpoint of the runs `run_ids`.

    Raises:
        CheckpointError: unreadable, truncated or corrupted, of another format or package
            version, or of other runs.
    """
    header = read_header(path)
    if tuple(header.run_ids) != tuple(run_ids):
        raise CheckpointError(f"{path}: a checkpoint of other runs {list(header.run_ids)}")
    mine = versions()
    changed = sorted(
        k for k in set(mine) | set(header.versions) if mine.get(k) != header.versions.get(k)
    )
    if changed:
        diff = ", ".join(f"{k} {header.versions.get(k)} → {mine.get(k)}" for k in changed)
        raise CheckpointError(f"{path}: written by other package versions ({diff})")
    with path.open("rb") as handle:
        handle.readline()
        handle.readline()
        payload = handle.read()
    if len(payload) != header.payload_bytes:
        raise CheckpointError(
            f"{path}: truncated ({len(payload)} of {header.payload_bytes} payload bytes)"
        )
    if hashlib.sha256(payload).hexdigest() != header.payload_sha256:
        raise CheckpointError(f"{path}: corrupted (payload sha256 differs from its header)")
    try:
        state = _Unpickler(io.BytesIO(payload), sb3_logger).load()
    except Exception as exc:  # any failure to rebuild the state: start again
        raise CheckpointError(
            f"{path}: cannot be unpickled ({type(exc).__name__}: {exc})"
        ) from None
    if not isinstance(state, TrainingState):
        raise CheckpointError(f"{path}: holds no training state")
    return header, state


class Checkpointer(BaseCallback):
    """Keeps a training's checkpoint: every `every` steps at a rollout boundary (after the
    other callbacks' rollout-start work, so a periodic evaluation of that boundary is in
    it), and once when training ends. Put it last in the callback list.

    Args:
        folder: the temporary run folder that keeps `CHECKPOINT_FILE`.
        every: steps between checkpoints (> 0).
        run_ids: ids of the runs the training is for (a checkpoint of other runs is
            never resumed).
        total: the training budget.
        others: the training's other callbacks, in order (they are saved with it).
        started: ISO time the training first started.
        wall_before: wall time of earlier processes of this training (s).
    """

    def __init__(
        self,
        folder: Path,
        every: int,
        run_ids: Sequence[str],
        total: int,
        others: Sequence[BaseCallback],
        started: str,
        wall_before: float = 0.0,
    ) -> None:
        super().__init__(verbose=0)
        self.folder = folder
        self.every = every
        self.run_ids = tuple(run_ids)
        self.total = total
        self.others = list(others)
        self.started = started
        self.wall_before = wall_before
        self._t0 = time.perf_counter()
        self._next = every
        self.saved = 0
        self.seconds = 0.0
        self.last_bytes = 0
        self.disabled = ""
        self.resumed_at: list[int] = []

    def resumed(self, folder: Path, wall_before: float, steps: int, every: int) -> None:
        """Take up the checkpoint again in this process (after unpickling it, taken at
        `steps`), every `every` steps from now on (the run's setting now; 0: no more)."""
        self.folder = folder
        self.wall_before = wall_before
        self._t0 = time.perf_counter()
        self.resumed_at.append(int(steps))
        if every <= 0:
            self.disabled = "checkpoint_every is 0"
        else:
            self.every, self.disabled = every, ""
            self._next = (int(steps) // every + 1) * every

    def summary(self) -> dict[str, Any]:
        """What the run's provenance records of its checkpoints."""
        return {
            "checkpoint_every": self.every,
            "written": self.saved,
            "seconds": self.seconds,
            "last_bytes": self.last_bytes,
            "resumed_at": list(self.resumed_at),
            **({"disabled": self.disabled} if self.disabled else {}),
        }

    def wall_s(self) -> float:
        """Wall time of the training so far, over every process (s)."""
        return self.wall_before + time.perf_counter() - self._t0

    def _on_step(self) -> bool:
        return True

    def _on_rollout_start(self) -> None:
        t = self.model.num_timesteps
        if t >= self._next and t < self.total:
            self._next = (t // self.every + 1) * self.every
            self.save(TRAINING)

    def _on_training_end(self) -> None:
        self.save(TRAINED)

    def save(self, phase: str) -> bool:
        """Write the checkpoint now; False when it could not be (see `disabled`)."""
        if self.disabled:
            return False
        start = time.perf_counter()
        state = TrainingState(
            model=self.model,
            callbacks=[*self.others, self],
            random_states=random_states(),
            wall_s=self.wall_s(),
            started=self.started,
        )
        try:
            payload = dump_state(state)
        except Exception as exc:  # a user's env or filter that does not pickle
            self.disabled = f"{type(exc).__name__}: {exc}"
            logger.warning(
                "checkpoints off for this training: its state does not pickle (%s)",
                self.disabled,
            )
            return False
        header = CheckpointHeader(
            format=FORMAT,
            versions=versions(),
            run_ids=self.run_ids,
            steps=int(self.model.num_timesteps),
            total=int(self.total),
            phase=phase,
            saved_at=time.time(),
            wall_s=state.wall_s,
            payload_bytes=len(payload),
            payload_sha256=hashlib.sha256(payload).hexdigest(),
        )
        ok = write(self.folder, header, payload)
        self.seconds += time.perf_counter() - start
        if ok:
            self.saved += 1
            self.last_bytes = len(payload)
        return ok


def claim(folder: Path) -> None:
    """Record this process as the writer of the temporary run folder `folder`."""
    data = {"host": socket.gethostname(), "pid": os.getpid(), "since": time.time()}
    tmp = folder / f".{OWNER_FILE}.tmp-{os.getpid()}"
    tmp.write_text(json.dumps(data), encoding="utf-8")
    os.replace(tmp, folder / OWNER_FILE)


def owner_alive(folder: Path) -> bool:
    """Whether another live process on this host writes `folder` (a folder of another host
    counts as alive: only its own host can tell)."""
    try:
        data = json.loads((folder / OWNER_FILE).read_text(encoding="utf-8"))
        host, pid = str(data["host"]), int(data["pid"])
    except (OSError, ValueError, KeyError, TypeError):
        return False
    if pid == os.getpid() and host == socket.gethostname():
        return False
    if host != socket.gethostname():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def partials(run_dir: Path) -> list[Path]:
    """The temporary folders of earlier attempts at `run_dir`, newest first."""
    found = run_dir.parent.glob(f".{run_dir.name}.partial-*")
    return sorted((p for p in found if p.is_dir()), key=_mtime, reverse=True)


def _mtime(path: Path) -> float:
    try:
        return path.stat().st_mtime
    except OSError:
        return 0.0


def take_up_partials(
    run_dirs: Sequence[Path], run_ids: Sequence[str], take_over: bool
) -> tuple[list[Path], Path | None]:
    """The temporary folders a training writes, and the checkpoint to resume from.

    The newest folder of an earlier attempt at the first run that holds a checkpoint of
    these runs (by its header; `load` checks the rest) is taken up again, with its
    TensorBoard log; the other runs get new folders. Folders of earlier attempts are
    removed, unless a live process of this host writes them and `take_over` is False (the
    caller does not hold the training's lock): those are left alone.
    """
    chosen: Path | None = None
    resume: Path | None = None
    for candidate in partials(run_dirs[0]):
        if not take_over and owner_alive(candidate):
            continue
        path = candidate / CHECKPOINT_FILE
        if not path.is_file():
            continue
        try:
            header = read_header(path)
        except CheckpointError as exc:
            logger.warning("%s; not resumed from", exc)
            continue
        if tuple(header.run_ids) != tuple(run_ids):
            logger.warning("%s: a checkpoint of other runs; not resumed from", path)
            continue
        chosen, resume = candidate, path
        break
    for run_dir in run_dirs:
        for leftover in partials(run_dir):
            if leftover != chosen and (take_over or not owner_alive(leftover)):
                shutil.rmtree(leftover, ignore_errors=True)
    tmps = []
    for i, run_dir in enumerate(run_dirs):
        if i == 0 and chosen is not None:
            tmp = chosen
        else:
            run_dir.parent.mkdir(parents=True, exist_ok=True)
            tmp = Path(tempfile.mkdtemp(prefix=f".{run_dir.name}.partial-", dir=run_dir.parent))
            # mkdtemp makes the folder private; a finished run folder is readable like others.
            tmp.chmod(0o755)
        claim(tmp)
        tmps.append(tmp)
    return tmps, resume
