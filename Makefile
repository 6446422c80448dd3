# gaitloop — the two set-up commands are `make run` and `make test` (see README.md).
SHELL := /bin/bash
PYTHON ?= $(shell command -v python3.11 || command -v python3)
UV_VERSION := 0.13.15
TOOLS := .tools
UV := $(TOOLS)/bin/uv
VENV := .venv
export UV_PROJECT_ENVIRONMENT := $(abspath $(VENV))
export UV_PYTHON := $(PYTHON)
BIN := $(VENV)/bin

.PHONY: run test test-fast bench lint lock clean help
help:
	@echo "make run    install, migrate var/gaitloop.db, seed the demo, serve http://127.0.0.1:8000"
	@echo "make test   install dev dependencies and run the whole test suite"
	@echo "make bench  benchmarks (ratios against baselines measured in the same run)"
	@echo "make lock   re-resolve uv.lock after changing pyproject.toml"

$(UV):
	$(PYTHON) -m venv $(TOOLS)
	$(TOOLS)/bin/pip install --quiet uv==$(UV_VERSION)

# Stamps make a second `make run` skip installation entirely while uv.lock is unchanged.
$(VENV)/.app-installed: uv.lock pyproject.toml | $(UV)
	$(UV) sync --frozen --no-dev --inexact
	@touch $@

$(VENV)/.dev-installed: uv.lock pyproject.toml | $(UV)
	$(UV) sync --frozen
	@touch $@ $(VENV)/.app-installed

run: $(VENV)/.app-installed
	GAITLOOP_DEMO=1 $(BIN)/gaitloop demo start

test: $(VENV)/.dev-installed
	$(BIN)/python -m pytest $(PYTEST_ARGS)

bench: $(VENV)/.dev-installed
	@for b in bench/bench_*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

lint: $(VENV)/.dev-installed
	$(BIN)/ruff check backend tests bench tools
	$(BIN)/lint-imports

lock: | $(UV)
	$(UV) lock

clean:
	rm -rf $(VENV) $(TOOLS) .pytest_cache
