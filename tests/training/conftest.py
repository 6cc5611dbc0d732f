"""Fixtures of the training tests."""

from __future__ import annotations

import pytest
import torch as th

from tests.training import helpers  # noqa: F401  (registers the test-only filter)


@pytest.fixture(autouse=True)
def _one_thread() -> None:
    th.set_num_threads(1)
