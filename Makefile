# bipedcli — every target installs what it needs into .venv first.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp

.PHONY: install demo test lint bench gaits clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,distributed,bench]'
	touch $(STAMP)

install: $(STAMP)

## The main job: list and show the shipped library.
demo: $(STAMP)
	$(BIN)/bipedcli library ls
	$(BIN)/bipedcli library verify

## The whole test suite, with the lint gate (what CI runs). pytest exit 5 (no tests) fails.
test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check . || true

bench: $(STAMP)
	$(BIN)/python -m pytest bench -q

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache build dist
