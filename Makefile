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

.PHONY: run test test-fast screenshots bench lint lock clean help
help:
	@echo "make run    install, migrate var/gaitloop.db, seed the demo, serve http://127.0.0.1:8000"
	@echo "make test   install dev dependencies and run the whole test suite"
	@echo "make test-fast  the suite without browser tests and slow (closed-loop) ones"
	@echo "make screenshots  regenerate docs/images/*.png with the browser tests that take them"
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

# Tests run in PYTEST_WORKERS pytest-xdist processes (0: in this one). Each worker has its own
# PostgreSQL database and port range; modules that share a server stay on one worker (loadgroup).
PYTEST_WORKERS ?= 2
PYTEST := $(BIN)/python -m pytest -n $(PYTEST_WORKERS) --dist loadgroup
# the browser tests that save the guides' screenshots
SCREENSHOT_TESTS := $(addprefix tests/browser/,test_accessibility.py test_clinician.py \
	test_researcher_admin.py test_signin.py test_study.py test_therapist.py \
	test_therapist_tablet.py test_viewer_embed.py)

test: $(VENV)/.dev-installed
	$(PYTEST) $(PYTEST_ARGS)

test-fast: $(VENV)/.dev-installed
	$(PYTEST) -m "not browser and not slow" $(PYTEST_ARGS)

screenshots: $(VENV)/.dev-installed
	GAITLOOP_SCREENSHOTS=$(abspath docs/images) GAITLOOP_REQUIRE_BROWSER=1 \
	  $(PYTEST) $(SCREENSHOT_TESTS) $(PYTEST_ARGS)

bench: $(VENV)/.dev-installed
	@for b in bench/bench_*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

lint: $(VENV)/.dev-installed node_modules/.installed
	$(BIN)/ruff check backend tests bench tools
	$(BIN)/lint-imports
	$(BIN)/mypy --config-file mypy.ini
	npm run --silent check

# the frontend's checkers (typescript, eslint, prettier), pinned in package-lock.json
node_modules/.installed: package.json package-lock.json
	npm ci --no-audit --no-fund --loglevel=error
	@touch $@

lock: | $(UV)
	$(UV) lock

clean:
	rm -rf $(VENV) $(TOOLS) .pytest_cache .mypy_cache node_modules
