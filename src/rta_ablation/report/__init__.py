"""Reports: appendix and dependence tables, rliable statistics and figures from evaluation rows."""

from rta_ablation.report.build import ReportSettings, build_report
from rta_ablation.report.curves import noise_curves, noise_points, training_curves
from rta_ablation.report.dependence import (
    DependenceResult,
    DependenceRule,
    dependence_frame,
    dependence_test,
    paired_seed_drops,
)
from rta_ablation.report.estimators import (
    Interval,
    MeanStd,
    iqm,
    iqm_statistic,
    mean_statistic,
    nested_bootstrap_ci,
    pooled_mean_std,
    probability_of_improvement,
    probability_of_improvement_ci,
    rng_for,
    stratified_bootstrap_ci,
)
from rta_ablation.report.load import ReportDataError, load_rows, normalize_rows
from rta_ablation.report.paper import PaperResults, load_paper_results, paper_results_path
from rta_ablation.report.reproduction import (
    build_reproduction_page,
    filter_contrasts,
    reproduction_cells,
)
from rta_ablation.report.stats import (
    SeedPlan,
    aggregate_iqm_table,
    iqm_table,
    poi_table,
    seed_means,
    summarize_final,
)
from rta_ablation.report.tables import (
    Table,
    appendix_table,
    dependence_table,
    to_latex,
    to_markdown,
)

__all__ = [
    "DependenceResult",
    "DependenceRule",
    "Interval",
    "MeanStd",
    "PaperResults",
    "ReportDataError",
    "ReportSettings",
    "SeedPlan",
    "Table",
    "aggregate_iqm_table",
    "appendix_table",
    "build_report",
    "build_reproduction_page",
    "dependence_frame",
    "dependence_table",
    "dependence_test",
    "filter_contrasts",
    "iqm",
    "iqm_statistic",
    "iqm_table",
    "load_paper_results",
    "load_rows",
    "mean_statistic",
    "nested_bootstrap_ci",
    "noise_curves",
    "noise_points",
    "normalize_rows",
    "paired_seed_drops",
    "paper_results_path",
    "poi_table",
    "pooled_mean_std",
    "probability_of_improvement",
    "probability_of_improvement_ci",
    "reproduction_cells",
    "rng_for",
    "seed_means",
    "stratified_bootstrap_ci",
    "summarize_final",
    "to_latex",
    "to_markdown",
    "training_curves",
]
