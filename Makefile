# The two commands a newcomer runs (README): `make demo` and `make test`.
PYTHON ?= python3
SCENARIO ?= scenarios/fig02_blast_velocity_feedback.toml

.PHONY: setup setup-test demo test lint fmus

# The core only: build, run, flutter, check (pyproject.toml's dependencies).
setup:
	$(PYTHON) -m pip install -q -e .

# Every extra (cluster, ssp, report, pythonfmu) and the test tools, then clang, VDMCheck2 ...
setup-test:
	$(PYTHON) -m pip install -q -e ".[all,test]"
	bash tools/setup-system.sh

fmus: setup
	$(PYTHON) build_fmu.py

# Sets up, builds every FMU when missing or stale, and runs one paper figure end to end.
demo: fmus
	$(PYTHON) -m wingflap run $(SCENARIO)

# ruff's lint rules and formatting ([tool.ruff] in pyproject.toml); changes nothing.
lint:
	$(PYTHON) -m ruff check .
	$(PYTHON) -m ruff format --check .

# Sets up (Python packages, clang, VDMCheck2), lints, and runs the whole test suite.
test: setup-test lint
	$(PYTHON) -m pytest -q
