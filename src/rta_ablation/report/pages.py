"""What the generated pages share: their rows read one variant at a time, their footer, writing."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pandas as pd

from rta_ablation.report.load import ReportDataError, normalize_rows
from rta_ablation.rows import ACTIONS_COLUMN, DETERMINISTIC_ACTIONS

REPORT_COMMAND = "rta-ablate report"
"""The command whose sub-commands write the pages, as their footers name it."""

VARIANT_COLUMN = "variant"
"""Optional column naming a task setting (e.g. "literal", "act3"); rows of two never pool."""


def file_sha256(path: str | Path) -> str:
    """Hex sha256 of a file's bytes (what `sha256sum FILE` prints)."""
    digest = hashlib.sha256()
    with Path(path).open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def final_rows(table: pd.DataFrame) -> pd.DataFrame:
    """The table's final-evaluation rows, normalised, with a string `variant` column.

    Each variant is normalised on its own, so the same episode of two variants is not taken
    for a duplicate. Without a `variant` column every row gets the variant "".

    Args:
        table: episode rows with the columns `normalize_rows` requires.

    Raises:
        ReportDataError: the rows do not have the episode-row schema, or none is final.
    """
    final = phase_rows(table, "final")
    if final.empty:
        raise ReportDataError("the table holds no final-evaluation rows (phase == 'final')")
    return final


def phase_rows(table: pd.DataFrame, phase: str) -> pd.DataFrame:
    """Normalised rows of one phase ("final" or "train"), one variant at a time (see
    `final_rows`); rows evaluated with other than deterministic actions get a variant of
    their own (`+<mode>_actions` appended)."""
    normalize_rows(table.head(0))  # the schema check, even where no row is of this phase
    if VARIANT_COLUMN in table.columns:
        variants = table[VARIANT_COLUMN].fillna("").astype(str)
    else:
        variants = pd.Series("", index=table.index)
    variants = _with_action_mode(table, variants)
    # One phase only: periodic rows of runs with different budgets share timesteps.
    in_phase = table["phase"].astype(str) == phase if "phase" in table.columns else None
    if in_phase is None and phase != "final":
        return pd.DataFrame()
    frames = []
    for name in sorted(set(variants)):
        chosen = variants == name if in_phase is None else (variants == name) & in_phase
        if not chosen.any():
            continue
        part = normalize_rows(table.loc[chosen])
        part[VARIANT_COLUMN] = name
        frames.append(part)
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def _with_action_mode(table: pd.DataFrame, variants: pd.Series) -> pd.Series:
    """The variants with `+<mode>_actions` appended for rows evaluated with other than
    deterministic actions (the `actions` column), unless the label says so already: the
    two readings of one agent never pool in a cell."""
    if ACTIONS_COLUMN not in table.columns:
        return variants
    modes = table[ACTIONS_COLUMN].fillna(DETERMINISTIC_ACTIONS).astype(str)
    labels = [
        variant
        if mode == DETERMINISTIC_ACTIONS or f"+{mode}_actions" in variant
        else f"{variant}+{mode}_actions"
        for variant, mode in zip(variants, modes, strict=True)
    ]
    return pd.Series(labels, index=variants.index, dtype=str)


def generated_footer(source_name: str, source_sha256: str, command: str) -> list[str]:
    """The lines that close a generated page: its table, the table's sha256, and the
    command that writes the page again (tests run that command and compare the bytes)."""
    return [
        "---",
        "",
        f"Generated from `{source_name}` (sha256 `{source_sha256}`) by",
        "",
        "```",
        command,
        "```",
    ]


def write_page(out: str | Path, page: str) -> Path:
    """Write a generated page with LF line ends (its folder created); returns its path."""
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(page, encoding="utf-8", newline="\n")
    return path
