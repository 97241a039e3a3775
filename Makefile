# Fresh machine: `make demo` (set up + default run) and `make test` (set up + tests).
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: setup demo test test-all test-slow lint format bench screenshot clean

$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,lint,fastsim]'
	touch $@

setup: $(BIN)/.installed

demo: setup
	$(BIN)/pareto-shev sweep sweeps/default.toml --out sweeps/out/default
	$(BIN)/pareto-shev report sweeps/out/default --out reports/default

test: setup  # lint and format checks, then two test processes, one per core (tests/conftest.py: one thread each)
	$(BIN)/ruff format --check pareto_shev tests benchmarks
	$(BIN)/ruff check pareto_shev tests benchmarks
	$(BIN)/python -m pytest -q -n 2

test-all: setup  # the slow tests too (whole cycles that other tests already cover in part)
	$(BIN)/python -m pytest -q -n 2 -m "slow or not slow"

test-slow: setup  # only the slow tests (CI runs them after `make test`)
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
