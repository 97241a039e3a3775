# Fresh machine: `make demo` (set up + default run) and `make test` (set up + tests).
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
# BLAST-Lite 1.1.1 needs numpy < 2: an environment of its own (docs/battery-life.md)
BLAST_VENV ?= .venv-blast

.PHONY: setup setup-life demo test test-all test-slow lint format bench screenshot clean

$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,lint,fastsim]'
	touch $@

setup: $(BIN)/.installed

$(BLAST_VENV)/bin/.installed:
	$(PYTHON) -m venv $(BLAST_VENV)
	$(BLAST_VENV)/bin/python -m pip install --quiet --upgrade pip
	$(BLAST_VENV)/bin/python -m pip install --quiet 'blast-lite==1.1.1'
	touch $@

setup-life: $(BLAST_VENV)/bin/.installed  # `pareto-shev life --blast` and its tests

demo: setup
	$(BIN)/pareto-shev sweep sweeps/default.toml --out sweeps/out/default
	$(BIN)/pareto-shev report sweeps/out/default --out reports/default

test: setup setup-life  # lint and format checks, then two test processes, one per core (tests/conftest.py: one thread each)
	$(BIN)/ruff format --check pareto_shev tests benchmarks
	$(BIN)/ruff check pareto_shev tests benchmarks
	$(BIN)/python -m pytest -q -n 2

test-all: setup setup-life  # the slow tests too (whole cycles that other tests already cover in part)
	$(BIN)/python -m pytest -q -n 2 -m "slow or not slow"

test-slow: setup setup-life  # only the slow tests (CI runs them after `make test`)
	$(BIN)/python -m pytest -q -n 2 -m slow

lint: setup  # also run by `make test`; `make format` rewrites what --check refuses
	$(BIN)/ruff format --check pareto_shev tests benchmarks
	$(BIN)/ruff check pareto_shev tests benchmarks

format: setup
	$(BIN)/ruff format pareto_shev tests benchmarks

bench: setup
	$(BIN)/python benchmarks/bench_closed_loop.py

screenshot: setup  # docs/report_first_screen.png from the default sweep's report (needs Chromium)
	test -f reports/default/index.html || $(MAKE) demo
	$(BIN)/python docs/screenshot.py

clean:
	rm -rf $(VENV) reports/demo .pytest_cache
