"""Write the reproduction page (ours beside the paper's) from a tidy episode table.

    python scripts/reproduction_page.py docs/data/reproduction_episodes.csv.gz \
        --out docs/reproduction.md [--preamble docs/reproduction_notes.md]
"""

from __future__ import annotations

import sys

from rta_ablation.report.reproduction import main

if __name__ == "__main__":
    sys.exit(main())
