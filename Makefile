# Set-up is part of every target: the venv is created on first use and reused after.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
BIN    := $(VENV)/bin
# The paper's experiments (docs/experiments.md), 20 seeds each: `make reproduce` (29 minutes on 2 cores at a fast hour, 69 at a slow one; 18 December).
PAPER_PRESETS := fig3_baltazar fig4_arm12 fig5_real doubled_init
# Beyond the paper, the criteria comparison: `make reproduce-all` runs both sets.
EXTRA_PRESETS := criteria criteria_bayesopt
PRESETS ?= $(PAPER_PRESETS)

# Committed tables: `make reproduce` collects into $(RESULTS)/PRESET (compact .csv.xz).
RESULTS ?= results

.PHONY: run test test-slow lint wheel-check bench mutation reproduce reproduce-all figures report clean

$(PY):
	@echo "make: creating the virtual environment $(VENV) (first run only)"
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip

$(VENV)/.installed-run: pyproject.toml setup.py constraints.txt | $(PY)
	@echo "make: installing bodyschema and its dependencies into $(VENV) (first run only; 1-2 minutes)"
	$(PY) -m pip install -q -c constraints.txt -e .
	touch $@

$(VENV)/.installed-test: pyproject.toml setup.py constraints.txt | $(PY)
	@echo "make: installing bodyschema with the test extra into $(VENV) (first run only; 1-2 minutes)"
	$(PY) -m pip install -q -c constraints.txt -e '.[test]'
	touch $@ $(VENV)/.installed-run

## run: the smoke sweep (every selector, 2 seeds, seconds) on all cores, collected; prints the CSV paths
run: $(VENV)/.installed-run
	$(BIN)/bodyschema-run -m experiment=smoke hydra.sweep.dir=outputs/smoke resume=false overwrite=true > outputs-smoke.log 2>&1 \
	  || { cat outputs-smoke.log; exit 1; }
	@rm -f outputs-smoke.log
	$(BIN)/bodyschema-collect outputs/smoke --out outputs/smoke-collected

## test: the test suite on every core (pytest-xdist; slow tests excluded: `make test-slow` runs them)
test: $(VENV)/.installed-test
	$(PY) -m pytest -q -n auto $(PYTEST_ARGS)

## test-slow: the tests marked slow (real sweeps, kills, every documented command; CI runs them), on
## two workers; the tests that time signals run one after another on one of them (xdist_group)
test-slow: $(VENV)/.installed-test
	$(PY) -m pytest -q -m slow -n 2 --dist loadgroup $(PYTEST_ARGS)

## lint: ruff over the package, tests and scripts (CI runs it)
lint: $(VENV)/.installed-test
	$(BIN)/ruff check .

## wheel-check: build the wheel, install it in a clean venv (dependencies from $(VENV)), run smoke + collect +
## plot from it (CI runs it)
wheel-check: $(VENV)/.installed-run
	bash scripts/check_wheel.sh $(PY)

## mutation: which plausible bugs the tests let through (cosmic-ray, sampled per module; not in CI;
## MUTATION_ARGS="--per-module 40 --modules metrics kinematics"); writes outputs/mutation/
mutation: $(VENV)/.installed-test
	$(PY) -m pip install -q -c constraints.txt -e '.[mutation]'
	$(PY) scripts/mutation.py $(MUTATION_ARGS)

## bench: speed benchmarks, each against a plain reference in the same run
bench: $(VENV)/.installed-run
	$(PY) scripts/bench_kinematics.py
	$(PY) scripts/bench_selection.py
	$(PY) scripts/bench_estimators.py
	$(PY) scripts/bench_compliance.py
	$(PY) scripts/bench_rendering.py

## reproduce: each of the paper's presets as a sweep on all cores (resumable), collected into $(RESULTS)/NAME/
## (compact tables); wall times go to outputs/reproduce-times-DATE.txt (not tracked)
reproduce: $(VENV)/.installed-run
	@mkdir -p $(RESULTS) outputs
	@for preset in $(PRESETS); do \
	  start=$$(date +%s); \
	  echo "make reproduce: $$preset (log: multirun-$$preset.log)" >&2; \
	  $(BIN)/bodyschema-run -m experiment=$$preset progress=false > multirun-$$preset.log 2>&1 \
	    || { tail -20 multirun-$$preset.log; exit 1; }; \
	  $(BIN)/bodyschema-collect multirun/$$preset --out $(RESULTS)/$$preset --compact > /dev/null || exit 1; \
	  echo "$$preset: $$(( $$(date +%s) - start )) s wall"; \
	done | tee outputs/reproduce-times-$$(date +%Y-%m-%d).txt

## reproduce-all: the paper's presets and the criteria comparison
reproduce-all:
	$(MAKE) reproduce PRESETS="$(PAPER_PRESETS) $(EXTRA_PRESETS)"

## figures: every figure from the committed tables in results/ (no simulation) -> results/figures/
figures: $(VENV)/.installed-run
	$(PY) -c "from bodyschema.plot import figures_main; figures_main()" $(RESULTS)

## report: figures, then results/REPORT.md with every claim of the paper beside our measurement
report: $(VENV)/.installed-run
	$(PY) -m bodyschema.report $(RESULTS)

clean:
	rm -rf outputs multirun multirun-*.log .pytest_cache build
