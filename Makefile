# helicosim: `make run` (the paper study) and `make test` (the test suite) each set up
# a virtual environment in .venv, install the project, build the FMUs, then do their job.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
FMUS   := build/fmus/Heli3Dof.fmu build/fmus/Heli3DofController.fmu
FMU_SOURCES := $(wildcard fmu_src/*/*.py plant_fmu/*.py controller_fmu/*.py) harness/build.py harness/units.py

.PHONY: run test fmus venv clean bench scenarios references

$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $@

venv: $(BIN)/.installed

$(FMUS) &: $(BIN)/.installed $(FMU_SOURCES)
	$(BIN)/helicosim build

fmus: $(FMUS)

run: fmus
	$(BIN)/helicosim study --out out/study

test: fmus
	$(BIN)/python -m pytest

scenarios: $(BIN)/.installed
	$(BIN)/python -m scenarios.generate

references: $(BIN)/.installed
	$(BIN)/python -m tests.reference_csvs

bench: fmus
	$(BIN)/python bench/bench_loop.py

clean:
	rm -rf build out .pytest_cache
