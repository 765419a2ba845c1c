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

.PHONY: setup setup-test dem test bench lint clean-dumps clean-venv

# What `make dem` needs: LIGGGHTS from Debian and the suite's Python packages, nothing else.
setup:
	@bash scripts/setup.sh "$(PYTHON)" "$(VENV)" ""

# What `make test` needs on top: pytest and mpmath, and (as root) a one-node Slurm for the submission test.
setup-test:
	@bash scripts/setup.sh "$(PYTHON)" "$(VENV)" test

dem: setup
	$(PY) -m compare pipeline $(SCENE) $(RUN_OPTS)

# On every core (pytest-xdist; loadgroup keeps the tests that share a session report on one worker);
# TEST_JOBS=0 runs the suite in this one process.
TEST_JOBS ?= auto
test: setup-test
	$(PY) -m pytest -q -n $(TEST_JOBS) --dist loadgroup

bench: setup
	@bash scripts/setup.sh "$(PYTHON)" "$(VENV)" test,bench
	$(PY) benchmarks/run.py --out $(RUNS)/bench

lint:
	ruff check .

# Frees the disk a set's DEM runs take (the dumps: about 380 MB per default replica) and keeps what the report
# needs (tables, checks, fits, meta.json, logs). The runs then cannot be re-analysed from dumps: `make dem` redoes them.
clean-dumps: setup
	$(PY) -m dem_inputs clean-dumps $(SCENE) --runs $(RUNS)

clean-venv:
	rm -rf $(VENV)
