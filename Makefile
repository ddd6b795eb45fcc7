# Fresh machine: `make demo` runs the main job, `make test` runs lint + the whole test suite.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test test-noros lint bench venv clean sweep-demo

venv: $(STAMP)

$(STAMP): requirements-ros.txt requirements-dev.txt setup.py
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -r requirements-ros.txt -r requirements-dev.txt
	$(PY) -m pip install -q --no-deps --no-build-isolation -e .
	# simulate's ahead-of-time RK4 (numba.pycc, ~20 s, needs a C compiler); without it simulate uses the JIT
	$(PY) -m gyrocompass_sim.core._aot_build || echo "note: ahead-of-time build failed; simulate falls back to the JIT kernel"
	touch $(STAMP)

demo: $(STAMP)
	$(PY) -m gyrocompass_sim.demo --output-dir out/demo

# A small campaign (config/sweeps/example.yaml, the SPEC of issue 10) on a LocalCluster.
sweep-demo: $(STAMP)
	$(PY) -m gyrocompass_sim.cli sweep config/sweeps/example.yaml --output out/sweep-demo --overwrite

lint: $(STAMP)
	$(VENV)/bin/ruff check gyrocompass_sim test bench
	$(VENV)/bin/ruff format --check gyrocompass_sim test bench
	$(VENV)/bin/lint-imports
	$(VENV)/bin/mypy

test: lint
	$(VENV)/bin/pytest -q test

# The core without ROS: a venv with numpy/scipy/matplotlib only; ROS tests skip themselves.
NOROS := .venv-noros
$(NOROS)/.installed: requirements-core.txt
	test -x $(NOROS)/bin/python || $(PYTHON) -m venv $(NOROS)
	$(NOROS)/bin/python -m pip install -q -r requirements-core.txt
	touch $@

test-noros: $(NOROS)/.installed
	PYTHONPATH=$(CURDIR) $(NOROS)/bin/pytest -q -p no:cacheprovider test

bench: $(STAMP)
	$(PY) bench/bench_core.py
	$(PY) bench/bench_damping.py
	$(PY) bench/bench_batch.py
	$(PY) bench/bench_startup.py
	$(PY) bench/bench_replay.py
	$(PY) bench/bench_record.py
	$(PY) bench/bench_node.py

clean:
	rm -rf $(VENV) $(NOROS) out build install log *.egg-info
