# ReflectScan: `make run` starts the application on the simulated rig,
# `make test` runs the whole test suite.  Both install what is missing first.
.PHONY: run test setup bench

setup:
	@bash scripts/setup.sh

run: setup
	@bash scripts/run.sh

test: setup
	@.venv/bin/python -m pytest -q -p no:cacheprovider

bench: setup
	@for b in bench/bench_*.py; do .venv/bin/python $$b || exit 1; done
