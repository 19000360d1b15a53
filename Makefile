# Set-up is part of every target: a fresh clone needs only Python 3.11 and make.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: setup test demo bench lint clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

setup: $(STAMP)

test: $(STAMP)
	$(PY) -m pytest

# The main job on the default configs (the full paper pipeline arrives with the main-job issue).
demo: $(STAMP)
	$(VENV)/bin/indihinf synth configs/attitude.yaml --out results/attitude
	$(VENV)/bin/indihinf synth configs/position.yaml --out results/position
	$(VENV)/bin/indihinf synth configs/experimental/attitude.yaml --out results/experimental/attitude
	$(VENV)/bin/indihinf synth configs/experimental/position.yaml --out results/experimental/position
	for s in attitude-step attitude-disturbance attitude-input-disturbance position-disturbance \
	         position-input-disturbance wind-hover wind-waypoints; do \
	    $(VENV)/bin/indihinf simulate configs/scenarios/$$s.yaml --out results/sim/$$s || exit 1; done
	# identification (Sec. V-A): flight log -> identify -> a design config that references identified.yaml
	$(VENV)/bin/indihinf simulate configs/scenarios/identification-flight.yaml \
	    --out results/sim/identification-flight --log results/identify/flight-log.csv
	$(VENV)/bin/indihinf identify results/identify/flight-log.csv --out results/identify
	sed 's|^  tau_m_s: .*|  identified: identified.yaml|' configs/attitude.yaml > results/identify/attitude.yaml
	$(VENV)/bin/indihinf synth results/identify/attitude.yaml --out results/identify/synth

bench: $(STAMP)
	$(PY) -m benchmarks.run --out results/bench
	$(PY) -m benchmarks.structured --out results/bench
	$(PY) -m benchmarks.sim --out results/bench
	$(PY) -m benchmarks.identify --out results/bench

lint: $(STAMP)
	$(VENV)/bin/ruff check indihinf cli tests benchmarks

clean:
	rm -rf $(VENV) results/attitude results/position results/experimental results/bench results/sim results/identify
