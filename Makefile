# The suite's commands. A new user needs two: `make dem` and `make test`.
SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
RUNS ?= runs
SCENE ?= default
# Launcher and ranks are configuration: e.g. make dem RANKS=4 LAUNCHER="srun -n {ranks}"
RANKS ?=
LAUNCHER ?=
RUN_OPTS = --runs $(RUNS) $(if $(RANKS),--ranks $(RANKS)) $(if $(LAUNCHER),--launcher '$(LAUNCHER)')

# One BLAS thread: the solver's small systems run slower with threaded BLAS.
export OMP_NUM_THREADS ?= 1
export OPENBLAS_NUM_THREADS ?= 1

.PHONY: setup dem test bench lint clean-venv

setup:
	@bash scripts/setup.sh "$(PYTHON)" "$(VENV)" test

dem: setup
	$(PY) -m compare pipeline $(SCENE) $(RUN_OPTS)

test: setup
	$(PY) -m pytest -q

bench: setup
	@bash scripts/setup.sh "$(PYTHON)" "$(VENV)" test,bench
	$(PY) benchmarks/run.py --out $(RUNS)/bench

lint:
	ruff check .

clean-venv:
	rm -rf $(VENV)
