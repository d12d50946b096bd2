# Two commands for a fresh machine: `make run` and `make test`.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test setup bench clean

$(STAMP): pyproject.toml constraints.txt
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "error: $(PYTHON) not found; install Python 3.11 or run 'make PYTHON=python3 ...'"; exit 2; }
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -c constraints.txt -e '.[test]'
	@touch $(STAMP)

setup: $(STAMP)

run: $(STAMP)
	$(BIN)/forkpilot run

# Multi-process tests over Zenoh pace themselves by the wall clock: they run after the rest, alone,
# so that a loaded machine cannot make their timing bounds flaky.
test: $(STAMP)
	$(BIN)/python -m pytest -n 2 --dist loadfile -q -m "not zenoh"
	$(BIN)/python -m pytest -q -m zenoh

bench: $(STAMP)
	$(BIN)/forkpilot bench

clean:
	rm -rf $(VENV) build src/*.egg-info .pytest_cache
