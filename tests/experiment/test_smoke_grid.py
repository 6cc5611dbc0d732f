"""The main job end to end: the smoke grid, then its report (LaTeX compiles, PNGs open)."""

from __future__ import annotations

import io
import shutil
import subprocess
from pathlib import Path

import pytest

from rta_ablation.experiment.grid import load_grid, plan_grid
from rta_ablation.experiment.runner import run_grid
from rta_ablation.experiment.store import collect
from rta_ablation.report import build_report

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def smoke_results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    results = tmp_path_factory.mktemp("smoke") / "results"
    plan = plan_grid(load_grid(ROOT / "configs" / "smoke.yaml"), results)
    outcome = run_grid(plan, workers=2, stream=io.StringIO(), poll=0.5)
    assert (outcome.done, outcome.failed) == (len(plan.trainings), 0)
    return results


@pytest.fixture(scope="module")
def smoke_report(smoke_results: Path) -> Path:
    return build_report(
        smoke_results, smoke_results.parent / "report", compare_paper=True, reps=200
    )


def test_smoke_grid_rows_are_complete(smoke_results: Path) -> None:
    table = collect(smoke_results)
    final = table[table["phase"] == "final"]
    # 44 agents x (3 episodes with the RTA + 3 without).
    assert len(final) == 44 * 6
    assert set(table["env"]) == {"pendulum", "docking2d", "docking3d"}
    # The simplex filters keep every constraint with the RTA on; the continuous-barrier ASIF
    # may ride the speed limit a little outside it (docs/rta.md), never by much here.
    with_rta = final[final["eval_rta"]]
    simplex = with_rta["rta"].str.endswith("simplex")
    assert (with_rta.loc[simplex, "violations"] == 0).all()
    assert (with_rta["worst_constraint"] > -0.05).all()
    violated = with_rta["violations"] > 0
    assert (with_rta.loc[violated, "worst_constraint"] < 0).all()


def test_smoke_report_pngs_open(smoke_report: Path) -> None:
    from matplotlib import image

    pngs = sorted(smoke_report.parent.rglob("*.png"))
    assert pngs
    for png in pngs:
        pixels = image.imread(png)
        assert pixels.ndim == 3 and pixels.shape[0] > 200 and pixels.shape[1] > 200
    index = smoke_report.read_text(encoding="utf-8")
    assert all(png.name in index for png in pngs)


@pytest.mark.skipif(
    shutil.which("pdflatex") is None, reason="no LaTeX engine (pdflatex) on this machine"
)
def test_smoke_report_latex_compiles(smoke_report: Path) -> None:
    tex_files = sorted(smoke_report.parent.rglob("tables.tex"))
    assert tex_files
    for tex in tex_files:
        result = subprocess.run(
            ["pdflatex", "-interaction=nonstopmode", "-halt-on-error", tex.name],
            cwd=tex.parent,
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert result.returncode == 0, result.stdout[-3000:]
