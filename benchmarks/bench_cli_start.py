"""Start-up time of the command line: `rta-ablate --help` beside a bare interpreter.

Each repeat runs, alternating, `python -c pass` and the console script's work (this
interpreter importing `rta_ablation.cli` and calling `main(["--help"])`) in fresh processes,
timed from outside. Prints the medians and their difference: what the package adds to the
interpreter's own start.

    python benchmarks/bench_cli_start.py --repeats 15
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

HELP = "from rta_ablation.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass"


def wall_seconds(code: str) -> float:
    """Wall seconds of one fresh interpreter running `code` (output discarded)."""
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args()
    bare, cli = [], []
    for _ in range(args.repeats):
        bare.append(wall_seconds("pass"))
        cli.append(wall_seconds(HELP))
    b, c = statistics.median(bare), statistics.median(cli)
    print(f"python -c pass       median {b:.3f} s over {args.repeats}")
    print(f"rta-ablate --help    median {c:.3f} s over {args.repeats}")
    print(f"added by the package        {c - b:.3f} s")


if __name__ == "__main__":
    main()
