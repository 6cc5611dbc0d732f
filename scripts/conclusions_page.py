"""Test the paper's five conclusions on a tidy episode table and write the page.

    python scripts/conclusions_page.py docs/data/reproduction_episodes.csv.gz \
        --grid configs/grid.yaml --out docs/conclusions.md
"""

from __future__ import annotations

import sys

from rta_ablation.report.conclusions import main

if __name__ == "__main__":
    sys.exit(main())
