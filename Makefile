# vnode_dolfinx: set-up, demo, tests on two dolfinx stacks, benchmarks, lint.
#
#   make demo         set up if needed, run the main demo into out/ (with a PNG)
#   make test         set up if needed, the whole suite serially and under mpirun
#   make test-latest  the same on dolfinx 0.11 (PyPI wheel, Python 3.12 venv)
#   make bench        every benchmarks/bench_*.py, one JSON each in out/bench/
#   make lint         ruff check, ruff format --check (make format: fix both), import rules
SHELL := /bin/bash
.DEFAULT_GOAL := help

VENV ?= .venv
VENV_LATEST ?= .venv-latest
PY := $(VENV)/bin/python
PY_LATEST := $(VENV_LATEST)/bin/python
# The Debian leg uses the system launcher (Open MPI), the 0.11 leg the venv's (MPICH).
MPIRUN ?= $(shell test -x /usr/bin/mpirun && echo /usr/bin/mpirun || command -v mpirun)
MPIRUN_LATEST ?= $(VENV_LATEST)/bin/mpirun
# The main demo; every demo takes --quick and --out DIR.
DEMO ?= demos/demo_scalpel.py
DEMO_ARGS ?=
NP ?= 1
# e.g. BENCH_ARGS='--quick --only elasticity_slice' or '--ranks 2'
BENCH_ARGS ?=

export OMPI_ALLOW_RUN_AS_ROOT := 1
export OMPI_ALLOW_RUN_AS_ROOT_CONFIRM := 1
export MPLBACKEND := Agg

.PHONY: help setup setup-latest demo test test-latest test-serial bench lint format clean

help:
	@sed -n 's/^#   //p' Makefile

setup:
	@bash scripts/setup.sh

setup-latest:
	@bash scripts/setup_latest.sh

demo: setup
ifeq ($(NP),1)
	$(PY) $(DEMO) --out out $(DEMO_ARGS)
else
	$(MPIRUN) -n $(NP) $(PY) $(DEMO) --out out $(DEMO_ARGS)
endif

test: setup
	@bash scripts/run_tests.sh $(PY) $(MPIRUN)

test-serial: setup
	@SERIAL_ONLY=1 bash scripts/run_tests.sh $(PY) $(MPIRUN)

test-latest: setup-latest
	@bash scripts/run_tests.sh $(PY_LATEST) $(MPIRUN_LATEST)

bench: setup
	$(PY) benchmarks/run_all.py --out out/bench $(BENCH_ARGS)

$(VENV)/bin/ruff: | setup
	$(PY) -m pip install -q ruff==0.17.7

lint: $(VENV)/bin/ruff
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(PY) scripts/check_architecture.py

format: $(VENV)/bin/ruff
	$(VENV)/bin/ruff check --fix .
	$(VENV)/bin/ruff format .

clean:
	rm -rf out out_* .pytest_cache .ruff_cache
