# Quick start: `make demo` and `make test` (each creates .venv when missing).
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test fuzz bench clean install

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): pyproject.toml Makefile | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[test,dask,scip,fly]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	@mkdir -p out
	$(BIN)/optuav map models/example1.toml
	$(BIN)/python comparisons/paper_examples.py --demo --out out
	$(BIN)/optuav solve models/example1.toml --planner full-info --mission out/example1_mission \
		--geojson out/example1.geojson --html out/example1.html --animate out/example1.gif

# coverage floors of optuav/, percent (lines and branches checked separately; see README "Development")
COV_LINES    ?= 95
COV_BRANCHES ?= 90
COV_JSON     := build/coverage.json

# the tests, the docstring examples and the Markdown examples, under line + branch coverage
test: $(STAMP)
	$(BIN)/python -m pytest tests optuav README.md docs models --cov --cov-report=term-missing:skip-covered \
		--cov-report=json:$(COV_JSON) --cov-fail-under=$(COV_BRANCHES)
	$(BIN)/python tests/coverage_floor.py $(COV_JSON) --lines $(COV_LINES) --branches $(COV_BRANCHES) --readme README.md

# fresh random hypothesis examples (the tests' own counts); keep every failing one as an @example
fuzz: $(STAMP)
	HYPOTHESIS_PROFILE=fuzz $(BIN)/python -m pytest tests -k "hypothesis or random or fuzz or property"

bench: $(STAMP)
	@for f in benchmarks/bench_*.py; do echo "== $$f"; $(BIN)/python $$f --quick || exit 1; done

clean:
	rm -rf $(VENV) out build *.egg-info
