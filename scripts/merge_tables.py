"""Merge tidy episode tables (from `rta-ablate collect` and `reevaluate_runs.py`) into one.

    python scripts/merge_tables.py A.csv.gz B.csv.gz ... --out merged.csv.gz

Rows keep their order: the tables' rows one table after another. A run folder that appears
in two tables (the same `run` and `variant`) is taken from the later table only, so a table
collected again after more runs finished replaces its older copy. Gaps in the columns
that only some tables have are filled as `rta-ablate collect` fills them (sampled actions:
`deterministic`; noise: the nominal values).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

from rta_ablation.experiment.store import write_table
from rta_ablation.rows import fill_actions, fill_nominal_noise


def _read(path: Path) -> pd.DataFrame:
    return pd.read_parquet(path) if path.suffix == ".parquet" else pd.read_csv(path)


def merge(tables: list[pd.DataFrame]) -> pd.DataFrame:
    """The tables' rows, a (run, variant) pair from the last table that has it."""
    kept: list[pd.DataFrame] = []
    for i, table in enumerate(tables):
        later = pd.concat(tables[i + 1 :], ignore_index=True) if i + 1 < len(tables) else None
        if later is not None and {"run", "variant"} <= set(table.columns):
            seen = set(zip(later["run"], later["variant"].fillna(""), strict=True))
            mine = zip(table["run"], table["variant"].fillna(""), strict=True)
            table = table[[pair not in seen for pair in mine]]
        kept.append(table)
    return fill_actions(fill_nominal_noise(pd.concat(kept, ignore_index=True)))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("tables", type=Path, nargs="+", help=".csv, .csv.gz or .parquet")
    parser.add_argument("--out", type=Path, required=True, help="the merged table")
    args = parser.parse_args(argv)
    missing = [str(p) for p in args.tables if not p.is_file()]
    if missing:
        print(f"merge_tables: error: no such table: {', '.join(missing)}", file=sys.stderr)
        return 2
    merged = merge([_read(p) for p in args.tables])
    write_table(merged, args.out)
    print(f"{len(merged)} rows from {merged['run'].nunique()} runs -> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
