"""Reading evaluation rows from a results folder or a collected CSV/Parquet table."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from rta_ablation.errors import UserError
from rta_ablation.rows import (
    ACTIONS_COLUMN,
    EPISODE_KEY,
    EPISODE_METRICS,
    EXPERIMENT_KEY,
    FACTOR_PREFIX,
    FINAL_EVAL_FILE,
    NOISE_EVAL_GLOB,
    RUN_KEY,
    TRAIN_EVAL_FILE,
    fill_actions,
    fill_nominal_noise,
)

REQUIRED_COLUMNS: tuple[str, ...] = (
    *(c for c in EPISODE_KEY if c != "preset"),
    *EPISODE_METRICS,
)
"""Columns a report needs (rows without a `preset` get ""); the other `EPISODE_COLUMNS` are
kept when present."""

ROW_FILES: tuple[str, ...] = (FINAL_EVAL_FILE, TRAIN_EVAL_FILE)
"""File names of the per-run row tables inside a results folder."""

PUNISHMENT_COLUMN = "punishment_scale"
"""The punishment level of a row's run (`RunConfig.punishment_scale`); rows without the
column are at `DEFAULT_LEVEL`."""
DEFAULT_LEVEL = 1.0
PARENT_COLUMN = "init_from"
"""The folder name of the run a row's run started from ("" or no column: a fresh model)."""

_TRUE = frozenset({"true", "on", "1", "yes"})
_FALSE = frozenset({"false", "off", "0", "no"})


class ReportDataError(UserError, ValueError):
    """The rows given to the report are missing, malformed or ambiguous."""


def load_rows(source: str | Path) -> pd.DataFrame:
    """Load every evaluation row of a results folder or of one collected table.

    A folder is searched recursively for `final_eval.csv` and `train_eval.csv` (one pair per
    run folder) and the tables under noise `noise_eval*.csv`; paths with a component
    starting with "." (temporary folders of runs still being written) are skipped. A file
    must be a `.csv` or `.parquet` table holding all rows.

    Args:
        source: a results folder, or a `.csv` / `.parquet` file.

    Returns:
        The rows, normalised by `normalize_rows`.

    Raises:
        ReportDataError: nothing to read, or the rows do not have the episode-row schema.
    """
    path = Path(source)
    if path.is_dir():
        files = sorted(
            f
            for name in (*ROW_FILES, NOISE_EVAL_GLOB)
            for f in path.rglob(name)
            if not any(part.startswith(".") for part in f.relative_to(path).parts)
        )
        if not files:
            raise ReportDataError(
                f"no {' or '.join(ROW_FILES)} under {path}: pass the results folder of a grid "
                "or a collected .csv/.parquet table"
            )
        from rta_ablation.experiment.store import SETTING_COLUMNS, run_settings, run_variant

        variants: dict[Path, str] = {}
        settings: dict[Path, dict[str, object]] = {}
        frames = []
        for f in files:
            frame = pd.read_csv(f)
            if f.parent not in variants:
                variants[f.parent] = run_variant(f.parent)
                settings[f.parent] = run_settings(f.parent)
            frame["variant"] = variants[f.parent]
            for column, value in settings[f.parent].items():
                frame[column] = value
            frames.append(frame)
        frames = [f for f in frames if not f.empty]
        if not frames:
            raise ReportDataError(f"every row file under {path} is empty")
        rows = pd.concat(frames, ignore_index=True)
        unused = [c for c, default in SETTING_COLUMNS.items() if (rows[c] == default).all()]
        rows = rows.drop(columns=unused)
    else:
        rows = read_table(path)
    return normalize_rows(rows)


def read_table(source: str | Path) -> pd.DataFrame:
    """One stored table as it is: a collected table of rows, or `collect --runs-out`'s runs.

    Args:
        source: a `.csv`, `.csv.gz` or `.parquet` file (Parquet needs pyarrow).

    Raises:
        ReportDataError: the file is missing, of another format, or Parquet cannot be read.
    """
    path = Path(source)
    if not path.is_file():
        raise ReportDataError(f"{path} does not exist")
    name = path.name.lower()
    if name.endswith((".csv", ".csv.gz")):
        return pd.read_csv(path)
    if name.endswith((".parquet", ".pq")):
        try:
            return pd.read_parquet(path)
        except ImportError as exc:
            message = f"{path}: {exc} (Parquet needs pyarrow: pip install pyarrow)"
            raise ReportDataError(message) from exc
    raise ReportDataError(f"{path}: expected a .csv, .csv.gz or .parquet table of rows")


def normalize_rows(rows: pd.DataFrame) -> pd.DataFrame:
    """Check the schema and give every column the type the report relies on.

    `eval_rta` becomes bool (accepting booleans, 0/1, "True"/"False" and the reference
    table's "on"/"off"); `success` becomes float 0/1; names become strings. Rows under
    noise keep their noise columns (`rta_ablation.rows.NoiseLevel`), and where rows without
    noise are mixed in, those get the nominal values (noise "none", standard deviations 0,
    factors 1); rows without any noise column are left without. Exact duplicate
    episodes (the same run read twice: same `run` id where the rows have one) are dropped
    with a warning.

    Args:
        rows: rows with at least `REQUIRED_COLUMNS`.

    Returns:
        A new, normalised frame.

    Raises:
        ReportDataError: a required column is missing, a value cannot be read, or the same
            run (env, algorithm, filter, configuration, seed, preset) appears under two
            task variants (its cells would pool different tasks).
    """
    missing = [c for c in REQUIRED_COLUMNS if c not in rows.columns]
    if missing:
        raise ReportDataError(
            f"rows lack the column(s) {missing}; expected the episode-row schema "
            "(rta_ablation.experiment.EPISODE_COLUMNS)"
        )
    out = rows.copy()
    if "preset" not in out.columns:
        out["preset"] = ""
    for col in (*EXPERIMENT_KEY, "phase", "preset"):
        out[col] = out[col].fillna("").astype(str)
    bad_phase = sorted(set(out["phase"]) - {"train", "final"})
    if bad_phase:
        raise ReportDataError(f"unknown phase value(s) {bad_phase}; expected 'train' or 'final'")
    out["eval_rta"] = _to_bool(out["eval_rta"])
    for col in ("seed", "timestep", "episode"):
        out[col] = pd.to_numeric(out[col], errors="raise").astype(np.int64)
    out["success"] = _to_bool(out["success"]).astype(float)
    for col in (c for c in EPISODE_METRICS if c != "success"):
        out[col] = pd.to_numeric(out[col], errors="raise").astype(float)
    key = list(EPISODE_KEY)
    settings = []
    if PUNISHMENT_COLUMN in out.columns:
        level = pd.to_numeric(out[PUNISHMENT_COLUMN], errors="raise").astype(float)
        out[PUNISHMENT_COLUMN] = level.fillna(DEFAULT_LEVEL)
        settings.append(PUNISHMENT_COLUMN)
    if PARENT_COLUMN in out.columns:
        out[PARENT_COLUMN] = out[PARENT_COLUMN].fillna("").astype(str)
        settings.append(PARENT_COLUMN)
    key += settings
    if ACTIONS_COLUMN in out.columns:
        out = fill_actions(out)
        key.append(ACTIONS_COLUMN)
    if "noise" in out.columns:
        out = fill_nominal_noise(out)
        for col in ("obs_std", "action_std", *(c for c in out if c.startswith(FACTOR_PREFIX))):
            if col in out.columns:
                out[col] = pd.to_numeric(out[col], errors="raise").astype(float)
        key.append("noise")
    if "variant" in out.columns:
        out["variant"] = out["variant"].fillna("").astype(str)
        cell = [*RUN_KEY, *settings]
        counts = out.groupby(cell)["variant"].nunique()
        if (counts > 1).any():
            clash = counts[counts > 1].index[0]
            found = sorted(set(out.loc[(out[cell] == list(clash)).all(axis=1), "variant"]))
            raise ReportDataError(
                f"the run {dict(zip(cell, clash, strict=True))} appears under {len(found)} task "
                f"variants {found}: report one variant at a time (select rows by the "
                "`variant` column of the collected table)"
            )
        key.append("variant")
    if "run" in out.columns:
        # Two runs of one cell with different budgets (a screen and a full run) share their
        # early periodic timesteps: only rows of the same run are duplicates.
        key.append("run")
    dup = out.duplicated(subset=key, keep="first")
    if dup.any():
        warnings.warn(
            f"{int(dup.sum())} duplicate episode row(s) (same run, phase, timestep, eval_rta "
            "and episode) were dropped: is a run folder present twice?",
            stacklevel=2,
        )
        out = out.loc[~dup].reset_index(drop=True)
    return out


def _to_bool(values: pd.Series) -> pd.Series:
    """Booleans from bools, numbers or strings such as "on"/"off"."""
    if values.dtype == bool:
        return values.copy()

    def convert(value: object) -> bool:
        if isinstance(value, bool | np.bool_):
            return bool(value)
        if isinstance(value, int | float | np.integer | np.floating) and value in (0, 1):
            return bool(value)
        text = str(value).strip().lower()
        if text in _TRUE:
            return True
        if text in _FALSE:
            return False
        raise ReportDataError(f"cannot read {value!r} as a boolean (eval_rta / success)")

    return values.map(convert).astype(bool)
