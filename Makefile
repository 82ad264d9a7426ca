# Set-up is part of every target: the venv is created on first use and reused after.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python

.PHONY: run test bench clean

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip

$(VENV)/.installed-run: pyproject.toml | $(PY)
	$(PY) -m pip install -q -e .
	touch $@

$(VENV)/.installed-test: pyproject.toml | $(PY)
	$(PY) -m pip install -q -e '.[test]'
	touch $@ $(VENV)/.installed-run

## run: the default experiment (baltazar, RLS, random, 200 steps); prints the CSV path
run: $(VENV)/.installed-run
	$(VENV)/bin/bodyschema-run hydra.run.dir=outputs/default

## test: the test suite (slow tests excluded; `make test PYTEST_ARGS="-m slow"` runs them)
test: $(VENV)/.installed-test
	$(PY) -m pytest -q $(PYTEST_ARGS)

## bench: speed benchmarks, each against a plain reference in the same run
bench: $(VENV)/.installed-run
	$(PY) scripts/bench_kinematics.py
	$(PY) scripts/bench_selection.py
	$(PY) scripts/bench_estimators.py

clean:
	rm -rf outputs multirun .pytest_cache
