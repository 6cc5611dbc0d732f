"""The README's Python example runs as a script, prints, and refuses to overwrite its run."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _python_example() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## Python", 1)[1]
    match = re.search(r"```python\n(.*?)```", section, flags=re.S)
    assert match, "the README's Python section has no code block"
    return match.group(1)


def test_the_readme_python_example_runs_and_refuses_a_second_run(tmp_path: Path) -> None:
    script = tmp_path / "example.py"
    script.write_text(_python_example(), encoding="utf-8")
    first = subprocess.run(
        [sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=900
    )
    assert first.returncode == 0, first.stderr
    lines = first.stdout.strip().splitlines()
    assert len(lines) == 2  # the filtered action, then the run folder and a final row
    assert lines[1].startswith("results/example/pendulum_ppo_implicit_simplex_rta_punishment")
    assert "EpisodeRow(" in lines[1]
    assert (tmp_path / "results" / "example").is_dir()
    again = subprocess.run(
        [sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=900
    )
    assert again.returncode != 0 and "RunExistsError" in again.stderr
