# Developer targets. `make install` is the project's install step: the CPU build of torch
# first (constraints-cpu.txt keeps pip from pulling a CUDA build), then the project.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
WORKERS ?= 2

.PHONY: install demo check lint imports type test test-slow bench stress

$(BIN)/rta-ablate:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -c constraints-cpu.txt torch==2.13.0
	$(BIN)/pip install -c constraints-cpu.txt -e ".[dev]"

install: $(BIN)/rta-ablate

# The main job on the small default grid, then its report (a few minutes on 2 cores).
demo: install
	$(BIN)/rta-ablate run configs/smoke.yaml --workers $(WORKERS)
	$(BIN)/rta-ablate report results/smoke --out results/smoke/report --compare-paper

# The test command (CI runs exactly this after `make install`).
check: install lint imports type test

lint:
	$(BIN)/ruff check src tests scripts benchmarks
	$(BIN)/ruff format --check src tests scripts benchmarks

# The floors' contract (pyproject.toml, [tool.importlinter]).
imports:
	$(BIN)/lint-imports

type:
	$(BIN)/mypy

# pytest exits 5 when it collects no test: that is a failure here, not a pass.
test:
	$(BIN)/python -m pytest -q; status=$$?; \
	if [ $$status -eq 5 ]; then echo "no tests were collected" >&2; exit 1; fi; exit $$status

test-slow:
	$(BIN)/python -m pytest -q -m slow

bench:
	$(BIN)/python benchmarks/bench_rta.py

# The long scripted safety run of every filter (about 10 minutes on 2 cores).
stress:
	$(BIN)/python benchmarks/stress_rta.py --episodes 200 --workers $(WORKERS)
