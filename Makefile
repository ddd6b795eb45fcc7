# Fresh machine: `make demo` runs the main job, `make test` runs lint + the whole test suite.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test lint bench venv clean

venv: $(STAMP)

$(STAMP): requirements-ros.txt requirements-dev.txt setup.py
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -r requirements-ros.txt -r requirements-dev.txt
	$(PY) -m pip install -q --no-deps --no-build-isolation -e .
	touch $(STAMP)

demo: $(STAMP)
	$(PY) -m gyrocompass_sim.demo --output-dir out/demo

lint: $(STAMP)
	$(VENV)/bin/ruff check gyrocompass_sim test bench
	$(VENV)/bin/ruff format --check gyrocompass_sim test bench

test: lint
	$(VENV)/bin/pytest -q test

bench: $(STAMP)
	$(PY) bench/run_all.py

clean:
	rm -rf $(VENV) out build install log *.egg-info
