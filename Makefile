# Two commands on a fresh machine: `make demo` (the main job) and `make test` (the tests).
# `make docs` builds the documentation site into site/ (`.venv/bin/mkdocs serve` to browse it live).
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dashboards,ros,ros2,dev,docs]'
	touch $(STAMP)

.PHONY: venv demo test lint docs
venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/swarm run circle

# Pure tests (in one process, lockstep: no timing) share the cores; the ones that start
# processes or drive realtime Zenoh run on their own, as their timing bounds assume.
test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
	$(BIN)/python -m pytest -q -n auto -m 'unit or fuzz' --durations=10
	$(BIN)/python -m pytest -q -m 'not unit and not fuzz' --durations=10
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --quiet --site-dir /tmp/safeswarm-site

lint: $(STAMP)
	$(BIN)/ruff check . && $(BIN)/ruff format --check . && $(BIN)/mypy

docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict
