"""Run one tiny training in this process, killing it with SIGKILL at a chosen point.

    python -m tests.training.checkpoint_driver SPEC_JSON OUT [KILL]

KILL: `write:N` (right after the N-th checkpoint is written), `eval:N:M` (in the N-th
evaluation, at its M-th episode step, each row of a vector step counted), `final` (at the
start of the final evaluation), or nothing (train to the end). The tests compare a killed
and resumed run with an uninterrupted one.
"""

from __future__ import annotations

import json
import os
import signal
import sys
from typing import Any

import tests.training.helpers  # noqa: F401  (registers the test-only filters)
from rta_ablation.envs.docking import DockingBatch
from rta_ablation.training import RunSpec, checkpoint, train
from rta_ablation.training import evaluation as ev


def _die() -> None:
    os.kill(os.getpid(), signal.SIGKILL)


def install_kill(point: str) -> None:
    """Arrange for this process to die at `point` (see the module's text)."""
    kind, *args = point.split(":")
    if kind == "write":
        target, original = int(args[0]), checkpoint.write
        written = {"n": 0}

        def write(*a: Any, **k: Any) -> bool:
            ok = original(*a, **k)
            written["n"] += 1
            if written["n"] == target:
                _die()
            return ok

        checkpoint.write = write  # type: ignore[assignment]
    elif kind == "eval":
        nth, step = int(args[0]), int(args[1])
        calls = {"evaluations": 0, "steps": 0}
        evaluate, add = ev.Evaluator.evaluate, ev._Tally.add

        def counted(self: Any, *a: Any, **k: Any) -> Any:
            calls["evaluations"] += 1
            return evaluate(self, *a, **k)

        def tally(self: Any, *a: Any, **k: Any) -> None:
            if calls["evaluations"] == nth:
                calls["steps"] += 1
                if calls["steps"] == step:
                    _die()
            add(self, *a, **k)

        # Episodes stepped as arrays count a step per row of each vector step.
        vector_step = DockingBatch.step

        def rows(self: Any, slots: Any, actions: Any) -> Any:
            if calls["evaluations"] == nth:
                calls["steps"] += len(slots)
                if calls["steps"] >= step:
                    _die()
            return vector_step(self, slots, actions)

        ev.Evaluator.evaluate = counted  # type: ignore[method-assign]
        ev._Tally.add = tally  # type: ignore[method-assign]
        DockingBatch.step = rows  # type: ignore[method-assign]
    elif kind == "final":
        evaluate = ev.Evaluator.evaluate

        def final(self: Any, model: Any, phase: str, *a: Any, **k: Any) -> Any:
            if phase == "final":
                _die()
            return evaluate(self, model, phase, *a, **k)

        ev.Evaluator.evaluate = final  # type: ignore[method-assign]
    else:
        raise SystemExit(f"unknown kill point {point!r}")


def main() -> None:
    spec, out = json.loads(sys.argv[1]), sys.argv[2]
    if len(sys.argv) > 3 and sys.argv[3]:
        install_kill(sys.argv[3])
    result = train(RunSpec(out_dir=out, **spec))
    print(json.dumps(result.provenance.checkpoints))


if __name__ == "__main__":
    main()
