# ReflectScan: `make run` starts the application on the simulated rig,
# `make test` runs the whole test suite, `make lint` the linters.  All install what is missing first.
.PHONY: run test lint setup bench

setup:
	@bash scripts/setup.sh

run: setup
	@bash scripts/run.sh

test: setup
	@.venv/bin/python -m pytest -q -p no:cacheprovider

lint: setup
	@.venv/bin/ruff check .
	@.venv/bin/mypy
	@.venv/bin/lint-imports --no-cache --no-logo

bench: setup
	@for b in bench/bench_*.py; do .venv/bin/python $$b || exit 1; done
