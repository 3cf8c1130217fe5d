# ReflectScan: `make run` starts the application on the simulated rig,
# `make test` runs the whole test suite, `make bench` prints the benchmark table (bench/run.py).
# All three install what is missing first.
.PHONY: run test setup bench

setup:
	@bash scripts/setup.sh

run: setup
	@bash scripts/run.sh

test: setup
	@.venv/bin/python -m pytest -q -p no:cacheprovider

bench: setup
	@nice -n 10 .venv/bin/python bench/run.py
