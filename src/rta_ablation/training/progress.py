"""The progress file of a running training (steps, budget, wall time) for the grid runner."""

from __future__ import annotations

import json
import os
from pathlib import Path


def write_progress(path: Path, steps: int, total: int, elapsed_s: float) -> None:
    """Write a training's progress as JSON (`read_progress` reads it), atomically."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    data = {"steps": int(steps), "total": int(total), "elapsed_s": float(elapsed_s)}
    try:
        tmp.write_text(json.dumps(data), encoding="utf-8")
        os.replace(tmp, path)
    except OSError:  # progress is a courtesy: never fail a training over it
        tmp.unlink(missing_ok=True)


def read_progress(path: Path) -> tuple[int, int, float] | None:
    """(steps, total, elapsed seconds) from a progress file; None if absent or unreadable."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        return int(data["steps"]), int(data["total"]), float(data["elapsed_s"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
