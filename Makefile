# The two commands of the README: `make run` and `make test`; each bootstraps first.
VENV    := .venv
PY      := $(VENV)/bin/python
HARNESS := $(VENV)/bin/harness
RUN_DIR ?= runs/table1-s0

.PHONY: bootstrap run test test-slow bench lint lock test-latest

bootstrap:
	@bash scripts/bootstrap.sh

# The main job: the Table 1 experiment on the default scenes, and its report.
run: bootstrap
	$(HARNESS) doctor
	$(HARNESS) run table1 --out $(RUN_DIR)
	$(HARNESS) report $(RUN_DIR)
	@echo "report: $(RUN_DIR)/report.md"

test: bootstrap
	$(PY) -m pytest -q $(PYTEST_ARGS)

# The full-size experiments kept out of `make test` (minutes each).
test-slow: bootstrap
	$(PY) -m pytest -q -m slow $(PYTEST_ARGS)

# `make bench`, `make bench BENCH=canny`, or `make bench canny stereo`.
BENCH ?= $(filter-out bench,$(MAKECMDGOALS))
bench: bootstrap
	$(PY) -m benchmarks $(BENCH)

# The names after `make bench` are benchmarks, not targets.
ifeq (bench,$(firstword $(MAKECMDGOALS)))
$(filter-out bench,$(MAKECMDGOALS)):
	@:
endif

lint: bootstrap
	$(VENV)/bin/ruff check .

# Refresh requirements.lock from pyproject's ranges (LOCK_UPGRADE=1: newest allowed).
lock: bootstrap
	@bash scripts/lock.sh

# The newest versions the ranges allow, in a separate environment: drift shows here first.
test-latest:
	@VENV=.venv-latest LOCK=none bash scripts/bootstrap.sh
	.venv-latest/bin/python -m pytest -q $(PYTEST_ARGS)
