"""`import rta_ablation` registers the envs with Gymnasium, whichever is imported first."""

from __future__ import annotations

import subprocess
import sys

import pytest

IDS = ("rta_ablation/Pendulum-v0", "rta_ablation/Docking2D-v0", "rta_ablation/Docking3D-v0")


def _run(code: str) -> str:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


@pytest.mark.parametrize(
    "imports",
    [
        "import rta_ablation; import gymnasium as gym",
        "import gymnasium as gym; import rta_ablation",
        "import rta_ablation; import numpy; from gymnasium import make; import gymnasium as gym",
    ],
)
def test_every_env_is_registered_whatever_the_import_order(imports: str) -> None:
    code = f"{imports}\nfor i in {IDS!r}: gym.make(i).reset(seed=0)\nprint('ok')"
    assert _run(code) == "ok"


def test_importing_the_package_loads_neither_numpy_nor_gymnasium() -> None:
    code = "import sys, rta_ablation; print('numpy' in sys.modules, 'gymnasium' in sys.modules)"
    assert _run(code) == "False False"
