# ReflectScan: `make run` starts the application on the simulated rig,
# `make test` runs the whole test suite (as CI does), `make test-fast` the quick part of it (no test marked
# slow or gui), `make lint` the linters, `make bench` prints the benchmark table (bench/run.py).
# All install what is missing first.
# `make reference` re-renders the reference sessions with Mitsuba 3 (about half an hour).
.PHONY: run test test-fast lint setup bench reference

setup:
	@bash scripts/setup.sh

run: setup
	@bash scripts/run.sh

# one worker per core (pytest-xdist), each test file on one worker: its module fixtures are made once
test: setup
	@.venv/bin/python -m pytest -q -p no:cacheprovider -n auto --dist loadfile

# the tests that need no window and take under ~5 s each (markers in pyproject.toml)
test-fast: setup
	@.venv/bin/python -m pytest -q -p no:cacheprovider -n auto --dist loadfile -m "not slow and not gui"

lint: setup
	@.venv/bin/ruff check .
	@.venv/bin/mypy
	@.venv/bin/lint-imports --no-cache --no-logo

bench: setup
	@nice -n 10 .venv/bin/python bench/run.py

# regenerate the committed reference sessions (tests/data/reference) with Mitsuba 3
# (tooling only: docs/reference_renderer.md)
reference: setup
	@bash scripts/mitsuba_setup.sh >/dev/null
	@nice -n 10 .venv/bin/python scripts/render_reference.py fold-sheet-front fold-board-front \
		fold-sheet-colour-front fold-sheet-behind fold-sheet-near --spp 8192
	@nice -n 10 .venv/bin/python scripts/render_reference.py fold-sheet-front-512 fold-board-front-512 \
		fold-sheet-colour-front-512 --spp 4096
	@nice -n 10 .venv/bin/python scripts/render_reference.py glossy --spp 4096
