# Set-up is part of every target: a fresh clone needs only Python 3.11 and make.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: setup test test-fast demo bench lint clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

setup: $(STAMP)

# every test (the README's command; CI runs it), on both cores: the tests are independent, and the designs that
# start worker processes of their own still pass when both cores are busy (they are deterministic, none is timed)
test: $(STAMP)
	$(PY) -m pytest -n 2 --dist loadgroup

# the fast tier, under a minute: everything but the designs, flights and pipeline runs marked slow, on both cores
test-fast: $(STAMP)
	$(PY) -m pytest -m "not slow" -n 2

# The main job: every design and flight of the paper, the identification, and the report
# (results/paper/report.html); a second run reuses every stage whose inputs did not change.
demo: $(STAMP)
	$(VENV)/bin/indihinf run configs/paper.yaml --out results/paper

bench: $(STAMP)
	$(PY) -m benchmarks.run --out results/bench
	$(PY) -m benchmarks.structured --out results/bench
	$(PY) -m benchmarks.sim --out results/bench
	$(PY) -m benchmarks.identify --out results/bench
	$(PY) -m benchmarks.sweep --out results/bench
	$(PY) -m benchmarks.tests --out results/bench
	$(PY) -m benchmarks.summary --out results/bench

lint: $(STAMP)
	$(VENV)/bin/ruff check indihinf cli tests benchmarks

clean:
	rm -rf $(VENV) results/attitude results/position results/experimental results/bench results/sim results/identify results/paper
