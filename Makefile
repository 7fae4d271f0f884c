# The two commands of the README: `make run` and `make test`; each bootstraps first.
VENV   := .venv
PY     := $(VENV)/bin/python
OUT    ?= runs/table1

.PHONY: bootstrap run test bench lint

bootstrap:
	@bash scripts/bootstrap.sh

run: bootstrap
	$(VENV)/bin/harness doctor

test: bootstrap
	$(PY) -m pytest -q $(PYTEST_ARGS)

bench: bootstrap
	$(PY) -m benchmarks

lint: bootstrap
	$(VENV)/bin/ruff check .
