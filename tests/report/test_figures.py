"""Figures: lazy plotting import, image files that open with the expected size, legends."""

from __future__ import annotations

import subprocess
import sys

import matplotlib.image
import pandas as pd
import pytest

from rta_ablation.report import SeedPlan, iqm_table, training_curves
from rta_ablation.report.figures import (
    SUCCESS_LIMITS,
    plot_config_comparison,
    plot_iqm_intervals,
    plot_rta_comparison,
    plot_training_curves,
    save_figure,
)


def test_importing_the_report_does_not_import_matplotlib():
    code = "import sys, rta_ablation.report; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.fixture(scope="module")
def curves(small_rows):
    return training_curves(small_rows[small_rows["phase"] == "train"])


def test_training_curve_figure_has_four_panels_and_opens(tmp_path, small_rows, curves):
    fig = plot_training_curves(curves, "docking2d", "explicit_simplex", "ppo")
    assert len(fig.axes) == 4
    png, pdf = save_figure(fig, tmp_path / "curves", dpi=100)
    image = matplotlib.image.imread(png)
    # 10 × 7 inches (2 panels of 5 × 3.2 per row, 2 rows, 0.6 for title and legend) at 100 dpi
    assert image.shape == (700, 1000, 4)
    assert image[..., :3].std() > 0.05  # not a blank canvas
    assert pdf.read_bytes().startswith(b"%PDF")


def test_a_stem_with_dots_keeps_them(tmp_path, curves):
    # A user's env `package.module:attr` gives a stem such as this one.
    fig = plot_training_curves(curves, "docking2d", "explicit_simplex", "ppo")
    png, pdf = save_figure(fig, tmp_path / "curves_ppo_my_pkg.envs-make_env", dpi=20)
    stem = "curves_ppo_my_pkg.envs-make_env"
    assert (png.name, pdf.name) == (f"{stem}.png", f"{stem}.pdf")
    assert png.is_file() and pdf.is_file()


def test_partial_curves_say_how_many_seeds(small_rows):
    rows = small_rows[~((small_rows["config"] == "rta_punishment") & (small_rows["seed"] == 14))]
    plan = SeedPlan.from_rows(rows)
    curves = training_curves(rows[rows["phase"] == "train"])
    fig = plot_training_curves(curves, "docking2d", "explicit_simplex", "ppo", plan=plan)
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "RTA punishment (3/4 seeds)" in labels
    assert "baseline" in labels


def test_comparison_figures(small_rows, curves):
    configs = plot_config_comparison(curves, "ppo", "explicit_simplex")
    assert len(configs.axes) == 2  # one env × (return, success)
    approaches = plot_rta_comparison(curves, "ppo", "rta_punishment")
    labels = [t.get_text() for t in approaches.legends[0].get_texts()]
    assert labels == ["Explicit Simplex", "Implicit Simplex"]
    final = small_rows[small_rows["phase"] == "final"]
    final = final[~((final["config"] == "baseline") & (final["seed"] == 11))]
    fig = plot_iqm_intervals(
        iqm_table(final, reps=50), "docking2d", "ppo", plan=SeedPlan.from_rows(final)
    )
    assert len(fig.axes) == 2
    ticks = [t.get_text() for t in fig.axes[0].get_yticklabels()]
    assert "Explicit Simplex / baseline (3/4 seeds)" in ticks
    assert "Explicit Simplex / RTA punishment" in ticks


def test_success_axes_span_zero_to_one_when_every_value_is_zero(small_rows, curves):
    zero = curves.copy()
    zero.loc[zero["metric"] == "success", ["mean", "lower", "upper"]] = 0.0
    fig = plot_training_curves(zero, "docking2d", "explicit_simplex", "ppo")
    success_panels = [ax for ax in fig.axes if ax.get_ylabel() == "success"]
    assert len(success_panels) == 2
    assert all(ax.get_ylim() == SUCCESS_LIMITS for ax in success_panels)
    final = small_rows[small_rows["phase"] == "final"].assign(success=0.0)
    iqm = plot_iqm_intervals(iqm_table(final, reps=50), "docking2d", "ppo")
    assert iqm.axes[1].get_xlim() == SUCCESS_LIMITS


def test_coinciding_curves_stay_visible(curves):
    same = curves[curves["config"] == "baseline"]
    twin = same.assign(config="rta_punishment")
    fig = plot_training_curves(
        pd.concat([same, twin], ignore_index=True), "docking2d", "explicit_simplex", "ppo"
    )
    for ax in fig.axes:
        first, second = ax.get_lines()
        assert (first.get_xydata() == second.get_xydata()).all()
        # the later curve is thinner, of another style and drawn above the first
        assert second.get_linewidth() < first.get_linewidth()
        assert second.get_linestyle() != first.get_linestyle()
        assert second.get_zorder() > first.get_zorder()
