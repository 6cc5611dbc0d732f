"""Session-wide test setup: a cost calibration cache that never measures nor touches ~/.cache."""

from __future__ import annotations

import dataclasses
import os
import socket
from collections.abc import Iterator

import pytest


@pytest.fixture(autouse=True, scope="session")
def cost_calibration_cache(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """Point the calibration cache at a temporary folder holding the package's stored
    figures as this host's calibration, so that `rta-ablate run --dry-run` in a test prints
    its estimate at once (and child processes inherit the variable)."""
    from rta_ablation import __version__
    from rta_ablation.experiment import calibration

    folder = tmp_path_factory.mktemp("cost-cache")
    here = dataclasses.replace(
        calibration.stored_calibration(),
        host=socket.gethostname(),
        version=__version__,
        torch_threads=calibration.TORCH_THREADS,
    )
    calibration.save_calibration(here, folder / calibration.CACHE_FILE)
    before = os.environ.get(calibration.CACHE_ENV_VAR)
    os.environ[calibration.CACHE_ENV_VAR] = str(folder)
    yield
    if before is None:
        os.environ.pop(calibration.CACHE_ENV_VAR, None)
    else:
        os.environ[calibration.CACHE_ENV_VAR] = before
