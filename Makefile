# The two commands a newcomer runs (README): `make demo` and `make test`.
PYTHON ?= python3
SCENARIO ?= scenarios/fig02_blast_velocity_feedback.toml

.PHONY: setup setup-test demo test fmus

setup:
	$(PYTHON) -m pip install -q -e .

setup-test:
	$(PYTHON) -m pip install -q -e ".[test]"
	bash tools/setup-system.sh

fmus: setup
	$(PYTHON) build_fmu.py

# Sets up, builds every FMU when missing or stale, and runs one paper figure end to end.
demo: fmus
	$(PYTHON) -m wingflap.cli.main run $(SCENARIO)

# Sets up (Python packages, clang, VDMCheck2) and runs the whole test suite.
test: setup-test
	$(PYTHON) -m pytest -q
