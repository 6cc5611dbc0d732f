"""Reproduction page: pooled means, seed-bootstrap intervals, paper marks, order, exact bytes.

The hand-made rows are PPO / 2D docking unless a test says otherwise. Every episode has
length 100 and, evaluated with the RTA, 2 interventions and correction 0.5; without it,
3 violating steps and correction 0. Returns are given per seed, so the means are by hand.
"""

from __future__ import annotations

import hashlib
import math
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

import pandas as pd
import pytest

from rta_ablation.cli import main
from rta_ablation.report.estimators import MeanStd
from rta_ablation.report.load import ReportDataError, read_table
from rta_ablation.report.paper import PaperResults
from rta_ablation.report.reproduction import (
    build_reproduction_page,
    filter_contrasts,
    reproduction_cells,
)
from rta_ablation.report.tables import format_number

NO_PAPER = PaperResults(values={})


def _cell(
    rta: str,
    config: str,
    eval_rta: bool,
    returns: dict[int, Sequence[float]],
    *,
    env: str = "docking2d",
    phase: str = "final",
    timestep: int | dict[int, int] = 1000,
    **extra: object,
) -> list[dict[str, object]]:
    """Episode rows of one cell: `returns[seed]` are that seed's episode returns."""
    rows = []
    for seed, values in returns.items():
        step = timestep[seed] if isinstance(timestep, dict) else timestep
        for episode, value in enumerate(values):
            rows.append(
                {
                    "run": f"{rta}-{config}-{seed}",
                    "env": env,
                    "algo": "ppo",
                    "rta": rta,
                    "config": config,
                    "seed": seed,
                    "preset": "sb3",
                    "phase": phase,
                    "timestep": step,
                    "eval_rta": eval_rta,
                    "episode": episode,
                    "eval_seed": 100 + episode,
                    "return": value,
                    "length": 100,
                    "success": value > 0,
                    "interventions": 2 if eval_rta else 0,
                    "violations": 0 if eval_rta else 3,
                    "correction": 0.5 if eval_rta else 0.0,
                    "infeasible": 0,
                    "termination_reason": "success" if value > 0 else "crash",
                    **extra,
                }
            )
    return rows


def _table(*cells: list[dict[str, object]]) -> pd.DataFrame:
    return pd.DataFrame([row for cell in cells for row in cell])


def _value(cells: pd.DataFrame, metric: str, **key: object) -> pd.Series:
    """The single row of `cells` for one metric and cell."""
    sel = cells["metric"] == metric
    for column, value in key.items():
        sel &= cells[column] == value
    assert sel.sum() == 1
    return cells.loc[sel].iloc[0]


def _table_rows(page: str, header: str = "| RTA ") -> list[list[str]]:
    """The body rows of every Markdown table of the page whose header starts with `header`."""
    rows: list[list[str]] = []
    keep = False
    for line in page.splitlines():
        if not line.startswith("| "):
            keep = False
        elif line.startswith("| ---"):
            continue
        elif not keep and line.startswith(header):
            keep = True
        elif keep:
            rows.append(line[2:-2].split(" | "))
    return rows


def test_mean_pools_every_final_episode_of_every_seed() -> None:
    # Seed 1: 0, 0, 0; seed 2: 3. Pooled (the paper's convention): 3 / 4 = 0.75, not the mean
    # of the seed means (1.5).
    table = _table(_cell("explicit_simplex", "baseline", True, {1: [0, 0, 0], 2: [3]}))
    cells = reproduction_cells(table, paper=NO_PAPER, reps=200)
    row = _value(cells, "return")
    assert row["mean"] == 0.75
    assert (row["n_seeds"], row["seeds"], row["n_episodes"]) == (2, "1, 2", 4)
    assert _value(cells, "interventions")["mean"] == 2.0
    assert _value(cells, "correction")["mean"] == 0.5


def test_equal_seeds_give_a_point_interval() -> None:
    table = _table(_cell("explicit_simplex", "baseline", True, {1: [2, 4], 2: [4, 2], 3: [3, 3]}))
    row = _value(reproduction_cells(table, paper=NO_PAPER, reps=200), "return")
    assert (row["mean"], row["lower"], row["upper"]) == (3.0, 3.0, 3.0)


def test_two_seeds_interval_is_the_range_of_the_seed_means() -> None:
    # Resampled means are 0, 0.5 or 1 with probabilities 1/4, 1/2, 1/4: the 2.5% and 97.5%
    # percentiles are the extremes.
    table = _table(_cell("explicit_simplex", "baseline", True, {1: [0, 0], 2: [1, 1]}))
    row = _value(reproduction_cells(table, paper=NO_PAPER, reps=2000), "return")
    assert (row["mean"], row["lower"], row["upper"]) == (0.5, 0.0, 1.0)


def test_single_seed_has_no_interval_and_no_mark() -> None:
    paper = PaperResults(
        values={
            ("ppo", "docking2d", "explicit_simplex", "baseline", True, "return"): MeanStd(9, 0, 1)
        }
    )
    table = _table(_cell("explicit_simplex", "baseline", True, {1: [1, 3]}))
    row = _value(reproduction_cells(table, paper=paper, reps=200), "return")
    assert row["mean"] == 2.0 and math.isnan(row["lower"]) and math.isnan(row["upper"])
    assert not row["outside"]
    page = build_reproduction_page(
        table, source_name="t.csv", source_sha256="0", paper=paper, reps=200
    )
    assert _table_rows(page)[0][7:9] == ["2.00", "9.00"]


def test_paper_mark_when_outside_the_interval_only() -> None:
    key = ("ppo", "docking2d", "explicit_simplex")
    paper = PaperResults(
        values={
            (*key, "baseline", True, "return"): MeanStd(10.0, 1.0, 1000),  # outside [3, 3]
            (*key, "rta_punishment", True, "return"): MeanStd(0.5, 1.0, 1000),  # inside [0, 1]
            (*key, "rta_punishment", False, "interventions_violations"): MeanStd(7.0, 1.0, 1000),
        }
    )
    table = _table(
        _cell("explicit_simplex", "baseline", True, {1: [3, 3], 2: [3, 3]}),
        _cell("explicit_simplex", "rta_punishment", True, {1: [0, 0], 2: [1, 1]}),
        _cell("explicit_simplex", "rta_punishment", False, {1: [0, 0], 2: [1, 1]}),
    )
    cells = reproduction_cells(table, paper=paper, reps=2000)
    assert _value(cells, "return", config="baseline")["outside"]
    assert not _value(cells, "return", config="rta_punishment", eval_rta=True)["outside"]
    # Without the RTA the paper's interventions_violations are violations: 3 everywhere, 7 out.
    assert _value(cells, "violations", eval_rta=False)["outside"]
    assert int(cells["outside"].sum()) == 2
    rows = _table_rows(
        build_reproduction_page(
            table, source_name="t.csv", source_sha256="0", paper=paper, reps=2000
        )
    )
    assert rows[0][7:9] == ["3.00 [3.00, 3.00]", "10.00 †"]
    assert rows[1][7:9] == ["0.50 [0.00, 1.00]", "0.50"]
    assert rows[2][13:15] == ["3.0 [3.0, 3.0]", "7.0 †"]


def test_shipped_paper_values_by_mode() -> None:
    table = _table(
        _cell("explicit_simplex", "baseline", True, {1: [1, 2], 2: [1, 2]}),
        _cell("explicit_simplex", "baseline", False, {1: [1, 2], 2: [1, 2]}),
        _cell("implicit_simplex", "baseline", False, {1: [1], 2: [1]}, env="pendulum"),
    )
    cells = reproduction_cells(table, reps=200)
    assert _value(cells, "return", eval_rta=True, env="docking2d")["paper"] == -25.5058
    assert _value(cells, "interventions", eval_rta=True)["paper"] == 269.127
    assert _value(cells, "violations", eval_rta=False, env="docking2d")["paper"] == 132.056
    assert math.isnan(_value(cells, "violations", env="pendulum")["paper"])
    assert math.isnan(_value(cells, "success", env="pendulum")["paper"])
    assert set(cells.loc[~cells["eval_rta"], "metric"]) == {
        "return",
        "success",
        "length",
        "violations",
    }


def test_rows_in_page_order() -> None:
    # Given in reverse: ASIF before simplex, corrected action first, off before on.
    cells = []
    for rta in ("none", "implicit_asif", "explicit_asif", "implicit_simplex", "explicit_simplex"):
        for config in ("rta_corrected_action", "baseline", "rta_punishment"):
            for eval_rta in (False, True):
                cells.append(_cell(rta, config, eval_rta, {1: [1.0]}))
    page = build_reproduction_page(
        _table(*cells), source_name="t.csv", source_sha256="0", paper=NO_PAPER, reps=10
    )
    order = [tuple(row[:3]) for row in _table_rows(page)]
    expected = [
        (rta, config, mode)
        for rta in (
            "Explicit Simplex",
            "Implicit Simplex",
            "Explicit ASIF",
            "Implicit ASIF",
            "No RTA",
        )
        for config in ("baseline", "RTA punishment", "RTA Corrected Action")
        for mode in ("on", "off")
    ]
    assert order == expected


def test_page_is_byte_identical_and_independent_of_row_order() -> None:
    table = _table(
        _cell("explicit_simplex", "baseline", True, {1: [0.1, -3.7], 2: [2.2, 5.0], 3: [1.0, 0]}),
        _cell("explicit_simplex", "baseline", False, {1: [0.3, -1.1], 2: [2.0, 4.5], 3: [0, 9]}),
    )
    first = build_reproduction_page(table, source_name="t.csv", source_sha256="0")
    assert build_reproduction_page(table, source_name="t.csv", source_sha256="0") == first
    shuffled = table.sample(frac=1.0, random_state=1).reset_index(drop=True)
    assert build_reproduction_page(shuffled, source_name="t.csv", source_sha256="0") == first
    assert first.endswith("```\n") and not first.endswith("\n\n")


def test_no_negative_zero() -> None:
    assert format_number(-0.004, 2) == "0.00"
    assert format_number(-0.04, 1) == "0.0"
    assert format_number(-0.006, 2) == "-0.01"
    assert format_number(float("nan"), 2) == "–"
    table = _table(_cell("explicit_simplex", "baseline", True, {1: [-0.001, 0.0], 2: [-0.002, 0]}))
    page = build_reproduction_page(table, source_name="t.csv", source_sha256="0", reps=200)
    assert "-0.0" not in page
    assert _table_rows(page)[0][7] == "0.00 [0.00, 0.00]"


def test_train_rows_are_ignored() -> None:
    final = _cell("explicit_simplex", "baseline", True, {1: [1, 3], 2: [2, 6]})
    train = _cell("explicit_simplex", "baseline", True, {1: [99], 2: [99]}, phase="train")
    train += _cell("explicit_simplex", "rta_punishment", True, {1: [5]}, phase="train")
    with_train = _table(final, [{**r, "timestep": 5000} for r in train])
    page = build_reproduction_page(with_train, source_name="t.csv", source_sha256="0", reps=200)
    alone = build_reproduction_page(_table(final), source_name="t.csv", source_sha256="0", reps=200)
    assert page == alone
    rows = _table_rows(page)
    assert len(rows) == 1 and rows[0][5] == "1,000"
    assert _value(reproduction_cells(with_train, reps=200), "return")["mean"] == 3.0


def test_budget_and_preset_per_cell() -> None:
    table = _table(
        _cell("explicit_simplex", "baseline", True, {1: [1], 2: [2]}, timestep=1_056_400),
        _cell(
            "explicit_simplex", "rta_punishment", True, {1: [1], 2: [2]}, timestep={1: 900, 2: 1000}
        ),
    )
    page = build_reproduction_page(table, source_name="t.csv", source_sha256="0", reps=10)
    rows = _table_rows(page)
    assert rows[0][3:7] == ["2: 1, 2", "2", "1,056,400", "sb3"]
    # Seeds trained for different budgets are different cells, the longer budget first.
    assert [r[3:6] for r in rows[1:]] == [["1: 2", "1", "1,000"], ["1: 1", "1", "900"]]


def test_one_section_per_variant() -> None:
    # The same episodes under two variants: neither is dropped as a duplicate of the other.
    table = _table(
        _cell("explicit_simplex", "baseline", True, {1: [1], 2: [3]}, variant="literal"),
        _cell("explicit_simplex", "baseline", True, {1: [5], 2: [7]}, variant="act3"),
    )
    cells = reproduction_cells(table, paper=NO_PAPER, reps=10)
    assert _value(cells, "return", variant="act3")["mean"] == 6.0
    assert _value(cells, "return", variant="literal")["mean"] == 2.0
    page = build_reproduction_page(table, source_name="t.csv", source_sha256="0", reps=10)
    headings = [line for line in page.splitlines() if line.startswith("#")]
    assert headings[2:] == [
        "## Variant `act3`",
        "### 2D Spacecraft Docking, PPO",
        "## Variant `literal`",
        "### 2D Spacecraft Docking, PPO",
    ]
    plain = build_reproduction_page(
        table.loc[table["variant"] == "act3"].drop(columns="variant"),
        source_name="t.csv",
        source_sha256="0",
        reps=10,
    )
    assert "Variant" not in plain and "## 2D Spacecraft Docking, PPO" in plain


def test_preamble_legend_and_footer() -> None:
    table = _table(_cell("explicit_simplex", "baseline", True, {1: [1], 2: [2]}))
    page = build_reproduction_page(
        table,
        source_name="docs/data/ep.csv.gz",
        source_sha256="ab12",
        preamble="Some *notes*.\n\n",
        reps=500,
        seed=3,
        preamble_name="docs/notes.md",
    )
    lines = page.splitlines()
    assert lines[:4] == [
        "# Reproduction: our final evaluations beside the paper's",
        "",
        "Some *notes*.",
        "",
    ]
    assert "3 distinct values" in page and "500 resamples" in page and "random seed 3" in page
    assert lines[-5:] == [
        "Generated from `docs/data/ep.csv.gz` (sha256 `ab12`) by",
        "",
        "```",
        "rta-ablate report reproduction docs/data/ep.csv.gz --out docs/reproduction.md "
        "--preamble docs/notes.md --reps 500 --seed 3",
        "```",
    ]


def test_bad_tables_are_reported() -> None:
    train_only = _table(_cell("explicit_simplex", "baseline", True, {1: [1]}, phase="train"))
    with pytest.raises(ReportDataError, match="no final-evaluation rows"):
        reproduction_cells(train_only)
    with pytest.raises(ReportDataError, match="lack the column"):
        reproduction_cells(train_only.drop(columns="return"))


@pytest.mark.parametrize("name", ["rows.csv", "rows.csv.gz", "rows.parquet"])
def test_read_table_formats(tmp_path: Path, name: str) -> None:
    if name.endswith(".parquet"):
        pytest.importorskip("pyarrow")
    table = _table(_cell("explicit_simplex", "baseline", True, {1: [1.5, 2.5]}))
    path = tmp_path / name
    if name.endswith(".parquet"):
        table.to_parquet(path, index=False)
    else:
        table.to_csv(path, index=False)
    loaded = read_table(path)
    assert loaded["return"].tolist() == [1.5, 2.5]
    other = tmp_path / "rows.txt"
    other.write_text("env\n", encoding="utf-8")
    with pytest.raises(ReportDataError, match=r"expected a \.csv"):
        read_table(other)


def test_the_command_writes_the_page_twice_identically(tmp_path: Path) -> None:
    table = _table(
        _cell("explicit_simplex", "baseline", True, {1: [1, 2], 2: [3, 4]}),
        _cell("explicit_simplex", "baseline", False, {1: [0, 2], 2: [1, 1]}),
    )
    source = tmp_path / "episodes.csv.gz"
    table.to_csv(source, index=False)
    notes = tmp_path / "notes.md"
    notes.write_text("Hand-written notes.\n", encoding="utf-8")
    out = tmp_path / "docs" / "reproduction.md"
    argv = ["report", "reproduction", str(source), "--out", str(out)]
    argv += ["--preamble", str(notes), "--reps", "300"]
    assert main(argv) == 0
    first = out.read_bytes()
    digest = hashlib.sha256(source.read_bytes()).hexdigest()
    text = first.decode("utf-8")
    assert "Hand-written notes." in text and f"sha256 `{digest}`" in text
    command = f"rta-ablate report reproduction {source} --out {out} --preamble {notes} --reps 300"
    assert command in text
    out.unlink()
    done = subprocess.run(
        [sys.executable, "-m", "rta_ablation.cli", *argv],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert out.read_bytes() == first


def test_the_command_reports_a_missing_table(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["report", "reproduction", str(tmp_path / "none.csv"), "--out", str(tmp_path / "r.md")]
    assert main(argv) == 2
    assert "does not exist" in capsys.readouterr().err
    assert not (tmp_path / "r.md").exists()


def test_the_committed_page_regenerates_byte_for_byte_from_the_committed_table(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    root = Path(__file__).resolve().parents[2]
    committed = (root / "docs" / "reproduction.md").read_text(encoding="utf-8")
    # The footer's own command (rta-ablate report reproduction ARGS), run from the
    # checkout's root, writing into a scratch file instead of the page.
    program, *args = committed.rsplit("```", 2)[-2].split()
    assert (program, *args[:2]) == ("rta-ablate", "report", "reproduction")
    out_at = args.index("--out") + 1
    assert args[out_at] == "docs/reproduction.md"
    scratch = tmp_path / "page.md"
    args[out_at] = str(scratch)
    figures = None
    if "--figures" in args:
        # The figures go into a scratch folder beside the scratch page, so the page's links
        # (relative to the page) come out the same.
        at = args.index("--figures") + 1
        figures = args[at]
        assert Path(figures).parent == Path("docs")
        args[at] = str(tmp_path / Path(figures).name)
    monkeypatch.chdir(root)
    assert main(args) == 0
    regenerated = scratch.read_text(encoding="utf-8").replace(str(scratch), "docs/reproduction.md")
    if figures is not None:
        regenerated = regenerated.replace(str(tmp_path / Path(figures).name), figures)
        written = sorted(p.name for p in (tmp_path / Path(figures).name).iterdir())
        assert written == sorted(p.name for p in (root / figures).glob("*.png"))
    assert regenerated == committed


def _with_interventions(rows: list[dict[str, object]], per_seed: dict[int, Sequence[float]]):
    """`rows` with interventions set per seed and episode index."""
    for row in rows:
        row["interventions"] = per_seed[int(row["seed"])][int(row["episode"])]  # type: ignore[call-overload]
    return rows


def test_contrasts_pair_episodes_of_the_same_agents() -> None:
    # Interventions vary a lot between episodes and seeds, but on every episode the implicit
    # simplex intervenes exactly 10 more times than the explicit one: the seed intervals of
    # the two cells overlap, the paired difference is -10 with a point interval.
    base = {1: [10.0, 200.0, 40.0], 2: [300.0, 5.0, 120.0], 3: [60.0, 90.0, 250.0]}
    plus = {s: [v + 10.0 for v in values] for s, values in base.items()}
    returns = {s: [1.0, 2.0, 3.0] for s in base}
    es = _with_interventions(_cell("explicit_simplex", "baseline", True, returns), base)
    im = _with_interventions(_cell("implicit_simplex", "baseline", True, returns), plus)
    # The implicit runs list their episodes in another order: pairing is by eval_seed.
    for row in im:
        row["episode"] = 2 - int(row["episode"])  # type: ignore[call-overload]
    table = _table(es, im).sample(frac=1.0, random_state=3)
    cells = reproduction_cells(table, paper=NO_PAPER, reps=200)
    lo_es = _value(cells, "interventions", rta="explicit_simplex")
    lo_im = _value(cells, "interventions", rta="implicit_simplex")
    assert lo_im["lower"] < lo_es["upper"]  # the unpaired intervals overlap
    contrasts = filter_contrasts(table, reps=200)
    row = contrasts.loc[contrasts["metric"] == "interventions"].iloc[0]
    assert (row["rta_a"], row["rta_b"]) == ("explicit_simplex", "implicit_simplex")
    assert row["difference"] == pytest.approx(-10.0)
    assert row["lower"] == pytest.approx(-10.0) and row["upper"] == pytest.approx(-10.0)
    assert bool(row["separated"])
    assert (int(row["n_seeds"]), int(row["n_pairs"])) == (3, 9)
    same = contrasts.loc[contrasts["metric"] == "return"].iloc[0]
    assert same["difference"] == 0.0 and not bool(same["separated"])


def test_contrasts_interval_includes_zero_when_the_sign_flips_between_seeds() -> None:
    returns = {s: [1.0, 2.0] for s in (1, 2, 3)}
    es = _with_interventions(
        _cell("explicit_simplex", "baseline", True, returns), {1: [5, 5], 2: [0, 0], 3: [9, 9]}
    )
    ea = _with_interventions(
        _cell("explicit_asif", "baseline", True, returns), {1: [0, 0], 2: [5, 5], 3: [8, 8]}
    )
    row = filter_contrasts(_table(es, ea), reps=500).iloc[0]
    assert row["metric"] == "interventions" and row["difference"] == pytest.approx(1 / 3)
    assert row["lower"] < 0.0 < row["upper"] and not bool(row["separated"])


def test_contrasts_leave_out_agents_trained_with_the_rta_and_other_budgets() -> None:
    returns = {1: [1.0], 2: [2.0]}
    table = _table(
        _cell("explicit_simplex", "rta_punishment", True, returns),
        _cell("implicit_simplex", "rta_punishment", True, returns),
        _cell("explicit_simplex", "baseline", True, returns, timestep=500),
        _cell("implicit_simplex", "baseline", True, returns),
        _cell("explicit_asif", "baseline", False, returns),
    )
    assert filter_contrasts(table, reps=50).empty
    page = build_reproduction_page(table, source_name="t.csv", source_sha256="0", reps=50)
    assert "filters compared on the same agents" not in page


def test_page_shows_the_contrasts_of_each_slice() -> None:
    returns = {1: [1.0, 3.0], 2: [2.0, 0.0]}
    table = _table(
        _cell("explicit_simplex", "baseline", True, returns),
        _cell("implicit_asif", "baseline", True, {1: [0.0, 1.0], 2: [1.0, -1.0]}),
    )
    page = build_reproduction_page(
        table, source_name="t.csv", source_sha256="0", paper=NO_PAPER, reps=100
    )
    assert "## 2D Spacecraft Docking, PPO: filters compared on the same agents" in page
    rows = _table_rows(page, header="| configuration ")
    assert len(rows) == 1
    row = rows[0]
    filters = "Explicit Simplex − Implicit ASIF"
    assert row[:6] == ["baseline", "1,000", "sb3", filters, "2: 1, 2", "4"]
    assert row[6].startswith("0.0 ") and row[8].startswith("1.25 [") and row[8].endswith("‡")
    assert len(_table_rows(page)) == 2


def test_training_figures_draw_each_slices_longest_runs(tmp_path: Path) -> None:
    from rta_ablation.report.reproduction import write_training_figures

    def runs(budget: int, run: str) -> list[dict[str, object]]:
        rows = []
        for step in range(0, budget + 1, 250):
            for mode in (True, False):
                rows += _cell(
                    "explicit_simplex",
                    "baseline",
                    mode,
                    {1: [1.0, 2.0]},
                    phase="train",
                    timestep=step,
                    run=run,
                )
        for mode in (True, False):
            rows += _cell(
                "explicit_simplex", "baseline", mode, {1: [1.0]}, timestep=budget, run=run
            )
        return rows

    table = _table(runs(1000, "full"), runs(500, "screen"))
    figures = write_training_figures(table, tmp_path / "figures")
    assert [(f.rta, f.preset, f.budget, f.path.name) for f in figures] == [
        ("explicit_simplex", "sb3", 1000, "_docking2d_ppo_explicit_simplex_sb3_1000.png")
    ]
    assert figures[0].path.read_bytes().startswith(b"\x89PNG")
    page = build_reproduction_page(
        table,
        source_name="t.csv",
        source_sha256="0",
        paper=NO_PAPER,
        reps=20,
        out_name=str(tmp_path / "page.md"),
        figures=figures,
        figures_name="figures",
    )
    link = "(figures/_docking2d_ppo_explicit_simplex_sb3_1000.png)"
    assert f"![Training curves, Explicit Simplex, sb3, 1,000 steps]{link}" in page
    assert "--figures figures --reps 20\n```" in page
    # A table without periodic rows has no figures.
    final_only = table.loc[table["phase"] == "final"]
    assert write_training_figures(final_only, tmp_path / "none") == []
