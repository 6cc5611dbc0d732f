# Developer targets. `make install` is the project's install step (CPU torch first).
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: install lint type test test-slow demo bench

install:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -c constraints-cpu.txt torch==2.13.0
	$(BIN)/pip install -c constraints-cpu.txt -e ".[dev]"

lint:
	$(BIN)/ruff check src tests scripts
	$(BIN)/ruff format --check src tests scripts

type:
	$(BIN)/mypy

test:
	$(BIN)/python -m pytest -q

test-slow:
	$(BIN)/python -m pytest -q -m slow

bench:
	$(BIN)/python scripts/bench_rta.py
