"""Reading rows from results folders and collected tables."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from rta_ablation.report import ReportDataError, load_rows, normalize_rows


def _write_runs(root, rows: pd.DataFrame) -> int:
    """One folder per run with its final_eval.csv and train_eval.csv, as the runner writes."""
    n = 0
    for (env, algo, rta, config, seed), run in rows.groupby(
        ["env", "algo", "rta", "config", "seed"]
    ):
        folder = root / f"{env}-{algo}-{rta}-{config}-{seed}"
        folder.mkdir(parents=True)
        run[run["phase"] == "final"].to_csv(folder / "final_eval.csv", index=False)
        run[run["phase"] == "train"].to_csv(folder / "train_eval.csv", index=False)
        n += 1
    return n


def test_results_folder_is_read_recursively(tmp_path, small_rows):
    runs = _write_runs(tmp_path / "grid", small_rows)
    assert runs == 2 * 3 * 4
    hidden = tmp_path / "grid" / ".tmp-run"  # a run still being written
    hidden.mkdir()
    small_rows.head(5).to_csv(hidden / "final_eval.csv", index=False)
    rows = load_rows(tmp_path)
    assert len(rows) == len(small_rows)
    assert rows["eval_rta"].dtype == bool
    assert set(rows["phase"]) == {"train", "final"}


def test_collected_csv_and_parquet(tmp_path, small_rows):
    small_rows.to_csv(tmp_path / "rows.csv", index=False)
    small_rows.to_csv(tmp_path / "rows.csv.gz", index=False)  # `collect --out x.csv.gz`
    small_rows.to_parquet(tmp_path / "rows.parquet")
    from_csv = load_rows(tmp_path / "rows.csv")
    from_gz = load_rows(tmp_path / "rows.csv.gz")
    from_parquet = load_rows(tmp_path / "rows.parquet")
    assert len(from_csv) == len(from_gz) == len(from_parquet) == len(small_rows)
    assert from_csv["return"].sum() == pytest.approx(from_parquet["return"].sum())
    pd.testing.assert_frame_equal(from_csv, from_gz)
    (tmp_path / "rows.txt").write_text("run\n", encoding="utf-8")
    with pytest.raises(ReportDataError, match=r"\.csv\.gz"):
        load_rows(tmp_path / "rows.txt")


def test_on_off_strings_are_booleans(tiny_rows):
    # the golden CSV spells eval_rta as the reference table does: "on"/"off"
    assert tiny_rows["eval_rta"].dtype == bool
    assert tiny_rows["eval_rta"].sum() == 12


def test_missing_column_is_named(small_rows):
    with pytest.raises(ReportDataError, match="violations"):
        normalize_rows(small_rows.drop(columns=["violations"]))


def test_unreadable_boolean_is_an_error(small_rows):
    bad = small_rows.head(3).assign(eval_rta="maybe")
    with pytest.raises(ReportDataError, match="maybe"):
        normalize_rows(bad)


def test_unknown_phase_is_an_error(small_rows):
    with pytest.raises(ReportDataError, match="phase"):
        normalize_rows(small_rows.head(3).assign(phase="warmup"))


def test_nothing_to_read(tmp_path):
    with pytest.raises(ReportDataError, match=r"final_eval\.csv"):
        load_rows(tmp_path)
    with pytest.raises(ReportDataError, match="does not exist"):
        load_rows(tmp_path / "absent")
    (tmp_path / "rows.txt").write_text("x")
    with pytest.raises(ReportDataError, match=r"\.csv, \.csv\.gz or \.parquet"):
        load_rows(tmp_path / "rows.txt")


def test_duplicate_episodes_are_dropped_with_a_warning(small_rows):
    doubled = pd.concat([small_rows.head(10), small_rows.head(10)])
    with pytest.warns(UserWarning, match="10 duplicate"):
        rows = normalize_rows(doubled)
    assert len(rows) == 10


def test_one_run_under_two_task_variants_is_refused_not_pooled(small_rows):
    a = small_rows.assign(variant="literal")
    b = small_rows.assign(variant="act3")
    with pytest.raises(
        ReportDataError, match=r"appears under 2 task variants \['act3', 'literal'\]"
    ):
        normalize_rows(pd.concat([a, b], ignore_index=True))
    # One variant: the same episodes are kept whole (no duplicate dropped).
    assert len(normalize_rows(b)) == len(small_rows)
    # Different runs may carry different labels (blocks of one grid with their own env
    # parameters): nothing is pooled, nothing refused.
    mixed = small_rows.assign(variant=np.where(small_rows["seed"] % 2 == 0, "literal", "x"))
    assert mixed["variant"].nunique() == 2
    assert len(normalize_rows(mixed)) == len(small_rows)


def test_periodic_rows_of_two_runs_of_one_cell_are_not_duplicates(small_rows):
    # A screen and a full run of the same cell share their early evaluation timesteps.
    train = small_rows.loc[small_rows["phase"] == "train"].head(10)
    screen = train.assign(run="cell-screen")
    full = train.assign(run="cell-full")
    assert len(normalize_rows(pd.concat([screen, full], ignore_index=True))) == 20
    with pytest.warns(UserWarning, match="10 duplicate"):
        assert len(normalize_rows(pd.concat([full, full], ignore_index=True))) == 10
