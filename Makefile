# bipedcli — every target installs what it needs into .venv first.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp

.PHONY: install demo claims test test-heavy lint bench gaits clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,distributed,bench,tune]'
	touch $(STAMP)

install: $(STAMP)

## The main job, end to end from the shipped library (no optimization needed): the reference
## gaits verified by re-integration, the chapter 6 gait walking blind over rough terrain, its
## stability as Floquet multipliers, and our numbers beside the thesis's. Results go to
## $(DEMO_LIB) (cached: a second `make demo` is instant).
DEMO_LIB ?= .demo-library
demo: $(STAMP)
	$(BIN)/bipedcli library ls --kind gait
	$(BIN)/bipedcli library verify --physics
	$(BIN)/bipedcli --library $(DEMO_LIB) simulate ch6-ba --terrain rough --delta 0.02 --seed 3 --duration 10 --fail-on-fall
	$(BIN)/bipedcli --library $(DEMO_LIB) poincare ch6-ba --plot $(DEMO_LIB)/ch6-ba-poincare.png
	$(BIN)/bipedcli report table

## The thesis's closed-loop claims beside ours (docs/claims.md): about 4.6 min wall cold
## on 2 workers (8.9 min of CPU), instant once the runs are in $(DEMO_LIB).
claims: $(STAMP)
	$(BIN)/bipedcli --library $(DEMO_LIB) report claims --workers 2 --markdown

## Regenerate the shipped reference gaits into library/ (solves only what is missing;
## `make gaits GAITS_ARGS=--force` re-solves everything).
gaits: $(STAMP)
	$(BIN)/python -m bipedcli.report.reference build --library library $(GAITS_ARGS)
	$(BIN)/python -m bipedcli.report.reference slipsl-build --library library $(GAITS_ARGS)
	$(BIN)/python -m bipedcli.report.reference table --library library
	$(BIN)/python -m bipedcli.report.reference slipsl-table --library library

## The whole test suite, with the lint gate (what CI runs). pytest exit 5 (no tests) fails.
test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q

## The tests marked heavy (many CPU minutes each: the full chapter 6 claim sweeps), not in CI.
test-heavy: $(STAMP)
	$(BIN)/python -m pytest -q -m heavy

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check . || true

## Benchmarks (plain scripts printing tables; figures go into docs/benchmarks.md by hand).
bench: $(STAMP)
	@for f in bench/bench_*.py; do echo "== $$f"; $(BIN)/python $$f || exit 1; done

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache build dist $(DEMO_LIB)
