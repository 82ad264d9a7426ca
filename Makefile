# Set-up is part of every target: the venv is created on first use and reused after.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
BIN    := $(VENV)/bin
# The paper's experiments (SPEC §5) and the criteria comparison: about 16 minutes on 2 cores.
PRESETS ?= fig3_baltazar fig4_arm12 fig5_real doubled_init criteria criteria_bayesopt

.PHONY: run test bench reproduce figures report clean

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip

$(VENV)/.installed-run: pyproject.toml | $(PY)
	$(PY) -m pip install -q -e .
	touch $@

$(VENV)/.installed-test: pyproject.toml | $(PY)
	$(PY) -m pip install -q -e '.[test]'
	touch $@ $(VENV)/.installed-run

## run: the smoke sweep (every selector, 2 seeds, seconds) on all cores, collected; prints the CSV paths
run: $(VENV)/.installed-run
	$(BIN)/bodyschema-run -m experiment=smoke hydra.sweep.dir=outputs/smoke resume=false > outputs-smoke.log 2>&1 \
	  || { cat outputs-smoke.log; exit 1; }
	@rm -f outputs-smoke.log
	$(BIN)/bodyschema-collect outputs/smoke --out outputs/smoke-collected

## test: the test suite (slow tests excluded; `make test PYTEST_ARGS="-m slow"` runs them)
test: $(VENV)/.installed-test
	$(PY) -m pytest -q $(PYTEST_ARGS)

## bench: speed benchmarks, each against a plain reference in the same run
bench: $(VENV)/.installed-run
	$(PY) scripts/bench_kinematics.py
	$(PY) scripts/bench_selection.py
	$(PY) scripts/bench_estimators.py

## reproduce: every paper preset as a sweep on all cores (resumable), collected into results/NAME/
reproduce: $(VENV)/.installed-run
	@mkdir -p results
	@for preset in $(PRESETS); do \
	  start=$$(date +%s); \
	  $(BIN)/bodyschema-run -m experiment=$$preset progress=false > multirun-$$preset.log 2>&1 \
	    || { tail -20 multirun-$$preset.log; exit 1; }; \
	  $(BIN)/bodyschema-collect multirun/$$preset --out results/$$preset > /dev/null || exit 1; \
	  echo "$$preset: $$(( $$(date +%s) - start )) s wall"; \
	done | tee results/reproduce-times.txt

## figures: every figure from the committed tables in results/ (no simulation) -> results/figures/
figures: $(VENV)/.installed-run
	$(PY) -c "from bodyschema.plot import figures_main; figures_main()" results

## report: figures, then results/REPORT.md with every claim of the paper beside our measurement
report: $(VENV)/.installed-run
	$(PY) -m bodyschema.report results

clean:
	rm -rf outputs multirun multirun-*.log .pytest_cache
