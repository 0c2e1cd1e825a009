# Two commands: `make demo` runs the product, `make test` runs the whole suite.
# Each creates .venv (Python 3.11) and installs what it needs first.

PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-fast lint bench clean chromium

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	@touch $(STAMP)

# The browser ground station with one sim vehicle: open the printed URL; Ctrl-C stops it.
demo: $(STAMP)
	$(BIN)/gcs demo

lint: $(STAMP)
	$(BIN)/ruff check gcs tests plugins
	$(BIN)/ruff format --check gcs tests plugins
	$(BIN)/mypy

# The browser tests drive Debian's chromium; Playwright never downloads a browser here.
chromium:
	@test -x /usr/bin/chromium || { \
	  SUDO=$$(test "$$(id -u)" = 0 || echo sudo); \
	  $$SUDO apt-get install -y -qq chromium >/dev/null 2>&1 || \
	  { $$SUDO apt-get update -qq && $$SUDO apt-get install -y -qq chromium; }; }
	@test -x /usr/bin/chromium || { echo "chromium could not be installed (apt-get install -y chromium)"; exit 1; }

test: $(STAMP) lint chromium
	$(BIN)/python -m pytest -q

# The pure and in-process tests, no real-clock flight: about 4 min on a shared 2-core
# machine. `make test` runs everything; both print the ten slowest tests (pyproject's addopts).
test-fast: $(STAMP)
	$(BIN)/python -m pytest -q -m 'not slow'

bench: $(STAMP)
	$(BIN)/gcs bench core

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache
	find gcs -name __pycache__ -type d -prune -exec rm -rf {} +
