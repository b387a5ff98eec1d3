# helicosim: `make run` (the paper study) and `make test` (the test suite) each set up
# a virtual environment in .venv, install the project, build the FMUs, then do their job.
# `make run` installs what running needs; `make test` adds the test and lint tools.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
PIP    := $(BIN)/python -m pip install -qq --disable-pip-version-check
#: the pinned versions of every package installed into .venv (see the file)
PINS   := -c constraints.txt
FMUS   := $(foreach d,. native fmi3,build/fmus/$(d)/Heli3Dof.fmu build/fmus/$(d)/Heli3DofController.fmu)
#: the project's Python packages (editable install: imported from these folders)
PY_PACKAGES := helicosim harness fmu_src plant_fmu controller_fmu scenarios systems
PY_SOURCES  := $(shell find $(PY_PACKAGES) -name '*.py' -not -path '*/__pycache__/*')
FMU_SOURCES := $(wildcard fmu_src/*/*.py fmu_src/native/*.[ch] plant_fmu/*.py controller_fmu/*.py helicosim/*.py)

.PHONY: run test test-fast lint format fmus venv venv-test clean bench scenarios references

$(BIN)/python:
	@echo "[setup] creating the virtual environment $(VENV) with $(PYTHON)"
	@$(PYTHON) -m venv $(VENV)
	@$(PIP) --upgrade pip

$(BIN)/.installed: pyproject.toml constraints.txt | $(BIN)/python
	@echo "[setup] installing helicosim and its dependencies (fmpy, pythonfmu, numpy, pandas, pyarrow, matplotlib, ziglang)"
	@$(PIP) $(PINS) -e .
	@touch $@

$(BIN)/.installed-test: pyproject.toml constraints.txt $(BIN)/.installed
	@echo "[setup] installing the test and lint tools (pytest, scipy, libcosimpy, dask, ruff, import-linter, mypy, build)"
	@$(PIP) $(PINS) -e '.[test]'
	@touch $@

# the bytecode of the project's modules, written once here: with PYTHONDONTWRITEBYTECODE set
# (as on many CI machines) every command would otherwise compile them again at start-up
$(VENV)/.bytecode: $(PY_SOURCES) | $(BIN)/.installed
	@$(BIN)/python -m compileall -q -j 0 $(PY_PACKAGES) >/dev/null
	@touch $@

venv: $(BIN)/.installed $(VENV)/.bytecode
venv-test: $(BIN)/.installed-test $(VENV)/.bytecode

$(FMUS) &: $(BIN)/.installed $(FMU_SOURCES)
	@echo "[build] building the FMUs into build/fmus (pythonfmu; native FMI 2.0 and 3.0 with zig cc)"
	@$(BIN)/helicosim build --dest build/fmus

fmus: $(FMUS)

run: venv fmus
	@echo "[run] the paper study (12 runs of 200 s: paper, rig and calibrated sets) and its robustness sweep (256 runs, native FMUs) -> out/study/report.html"
	$(BIN)/helicosim study --out out/study

test: venv-test fmus
	@echo "[test] the full suite (unit, fmu and integration tiers), one worker per core"
	$(BIN)/python -m pytest -n auto

test-fast: venv-test fmus
	@echo "[test] the suite without the slow tier (200 s closed loops, wheel install)"
	$(BIN)/python -m pytest -n auto -m "not slow"

lint: venv-test
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/python -m tests.lint_layers

format: venv-test
	$(BIN)/ruff check --fix .
	$(BIN)/ruff format .

scenarios: $(BIN)/.installed
	$(BIN)/python -m helicosim.scenarios.generate --dest scenarios

references: $(BIN)/.installed
	$(BIN)/python -m tests.reference_csvs

bench: venv-test fmus
	@echo "[bench] stepping per pair (C loop, harness C and Python loops, libcosim), sweep runs, peak RSS, start-up: one JSON line"
	$(BIN)/python bench/bench_all.py

clean:
	rm -rf build out .pytest_cache
