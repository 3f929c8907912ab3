# Quick start on a fresh machine:  make reproduce  (set up + dvc repro);  make test  (set up + tests)
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
export PATH := $(CURDIR)/$(BIN):$(PATH)
export DVC_NO_ANALYTICS := 1

.PHONY: setup reproduce test test-fast bench clean-data

setup: $(VENV)/.installed .dvc/config

# torch is pinned first: pip takes the CPU wheel on this disk instead of a multi-GB CUDA build.
# pip compiles every module's bytecode at install (40 of the set-up's 100 s here). Not skipped
# (--no-compile): where PYTHONDONTWRITEBYTECODE is set, as on this machine, nothing would cache the
# bytecode and every process would compile each module it imports again (the tests took 11.4
# instead of 8.5 minutes).
$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet torch==2.13.0
	$(BIN)/python -m pip install --quiet -e '.[test,cluster]'
	touch $@

.dvc/config:
	$(BIN)/dvc init --quiet
	$(BIN)/dvc config core.analytics false

reproduce: setup
	$(BIN)/dvc repro

# Test files run side by side, one per CPU (pytest-xdist; a file's fixtures are built once).
test: setup
	$(BIN)/python -m pytest -n auto --dist loadfile

# Controller-step and GP-fit timings (needs the segway artifacts: run `make reproduce` first).
bench: setup
	$(BIN)/python -m pipeline stage=bench system=segway_sim

test-fast: setup
	$(BIN)/python -m pytest -n auto --dist loadfile -m "not slow"

clean-data:
	rm -rf data multirun
