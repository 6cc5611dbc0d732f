"""The shipped copy of the paper's numbers and its lookup."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from rta_ablation.report import load_paper_results, paper_results_path

SHARED_REFERENCE = Path(__file__).resolve().parents[3] / "shared" / "reference"


def test_shipped_copy_matches_the_reference_table():
    reference = SHARED_REFERENCE / "paper_results.csv"
    if not reference.exists():
        pytest.skip(f"no reference table at {reference}")
    assert paper_results_path().read_bytes() == reference.read_bytes()


def test_lookup_of_docking_and_pendulum_cells():
    paper = load_paper_results()
    cell = paper.lookup("ppo", "docking2d", "explicit_simplex", "baseline", True, "return")
    assert (cell.mean, cell.std) == (-25.5058, 7.0824)
    # docking: interventions with the RTA on, violations with it off, in one column
    off = paper.lookup(
        "ppo", "docking2d", "explicit_simplex", "baseline", False, "interventions_violations"
    )
    assert (off.mean, off.std) == (132.056, 59.6531)
    # pendulum: interventions only with the RTA on; no success, no correction
    on = paper.lookup(
        "sac", "pendulum", "implicit_simplex", "baseline", True, "interventions_violations"
    )
    assert (on.mean, on.std) == (0.294, 0.725)
    assert (
        paper.lookup(
            "sac", "pendulum", "implicit_simplex", "baseline", False, "interventions_violations"
        )
        is None
    )
    assert paper.lookup("sac", "pendulum", "implicit_simplex", "baseline", True, "success") is None


def test_every_experiment_of_the_paper_is_present():
    paper = load_paper_results()
    experiments = {k[:4] for k in paper.values}
    # pendulum 2 algos × 4 configs; docking 2 envs × 2 algos × 4 RTAs × 5 configs
    assert len(experiments) == 2 * 4 + 2 * 2 * 4 * 5
    assert paper.has_experiment("ppo", "docking3d", "implicit_asif", "rta_corrected_action")
    assert not paper.has_experiment("ppo", "pendulum", "implicit_simplex", "baseline_punishment")
    assert all(not math.isnan(v.mean) for v in paper.values.values())
