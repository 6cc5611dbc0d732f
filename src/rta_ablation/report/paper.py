"""The paper's own final-evaluation numbers (shipped reference table), looked up by cell."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import pandas as pd

from rta_ablation.report.estimators import MeanStd

PAPER_SEEDS: tuple[int, ...] = (1630, 2241, 2320, 2990, 3281, 4930, 5640, 8005, 9348, 9462)
"""Training seeds of the paper (10 per experiment)."""

PAPER_EPISODES: int = 100
"""Final-evaluation episodes per seed and evaluation mode in the paper."""

PAPER_BUDGETS: dict[tuple[str, str], int] = {
    ("ppo", "pendulum"): 100 * 4000,
    ("ppo", "docking2d"): 100 * 10564,
    ("ppo", "docking3d"): 100 * 10564,
    ("sac", "pendulum"): 40 * 400,
    ("sac", "docking2d"): 1000 * 1000,
    ("sac", "docking3d"): 1000 * 1000,
}
"""Training steps per (algo, env) in the paper: epochs × epoch length of its hyperparameter
tables (the shipped presets' `total_timesteps`)."""

TABLE_METRICS: tuple[str, ...] = (
    "return",
    "length",
    "success",
    "interventions_violations",
    "correction",
)
"""Columns of an appendix table: interventions with the RTA on, violations with it off."""


@dataclass(frozen=True)
class PaperResults:
    """The paper's appendix values, one entry per (algo, env, rta, config, eval_rta, metric).

    Attributes:
        values: `MeanStd` per key; a metric the paper did not report is absent.
    """

    values: dict[tuple[str, str, str, str, bool, str], MeanStd]

    def lookup(
        self, algo: str, env: str, rta: str, config: str, eval_rta: bool, metric: str
    ) -> MeanStd | None:
        """The paper's mean ± std of one cell, or None where the paper has none.

        Args:
            algo, env, rta, config: the experiment (short names).
            eval_rta: evaluated with the RTA.
            metric: one of `TABLE_METRICS`.
        """
        return self.values.get((algo, env, rta, config, eval_rta, metric))

    def for_cell(self, cell: Mapping[str, object], metric: str) -> MeanStd | None:
        """`lookup` by a cell's columns (`algo`, `env`, `rta`, `config`, `eval_rta`)."""
        algo, env, rta, config = (str(cell[c]) for c in ("algo", "env", "rta", "config"))
        return self.lookup(algo, env, rta, config, bool(cell["eval_rta"]), metric)

    def has_experiment(self, algo: str, env: str, rta: str, config: str) -> bool:
        """Whether the paper reports this experiment at all."""
        return any(k[:4] == (algo, env, rta, config) for k in self.values)


def paper_results_path() -> Path:
    """Path of the reference table shipped inside the package."""
    return Path(str(resources.files("rta_ablation").joinpath("data").joinpath("paper_results.csv")))


def load_paper_results(path: str | Path | None = None) -> PaperResults:
    """Load the paper's appendix values.

    The reference table has `interventions_or_violations` for docking (interventions with the
    RTA on, violations off) and `interventions` for the pendulum (RTA on only); both become
    the metric "interventions_violations". Pendulum success is not reported (the paper's
    Table 1 gives 1.00 ± 0.00 for the configurations it lists).

    Args:
        path: a CSV with the reference columns; the shipped copy by default.
    """
    frame = pd.read_csv(path or paper_results_path())
    values: dict[tuple[str, str, str, str, bool, str], MeanStd] = {}
    for row in frame.to_dict("records"):
        eval_rta = str(row["eval_rta"]).strip().lower() == "on"
        algo, env, rta, config = (str(row[c]) for c in ("algo", "env", "rta", "config"))
        for metric in TABLE_METRICS:
            sources = (
                ("interventions_or_violations", "interventions")
                if metric == "interventions_violations"
                else (metric,)
            )
            for source in sources:
                mean, std = row.get(f"{source}_mean"), row.get(f"{source}_std")
                if _present(mean):
                    values[(algo, env, rta, config, eval_rta, metric)] = MeanStd(
                        mean=float(mean),
                        std=float(std) if _present(std) else float("nan"),
                        n=PAPER_EPISODES * len(PAPER_SEEDS),
                    )
                    break
    return PaperResults(values=values)


def _present(value: object) -> bool:
    if value is None:
        return False
    try:
        return not math.isnan(float(str(value)))
    except ValueError:
        return False
