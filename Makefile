# Two entry points: `make demo` and `make test`. Each creates .venv on first use.
VENV := .venv
PY := $(VENV)/bin/python
export MUJOCO_GL ?= egl
WORKERS ?= 2  # pytest-xdist workers of `make test` (0: one process; each test server draws its own loopback address)

$(VENV)/.installed: pyproject.toml scripts/setup.sh
	./scripts/setup.sh

.PHONY: setup demo test test-slow test-loaded lint bench
setup: $(VENV)/.installed

demo: $(VENV)/.installed
	$(VENV)/bin/clutternav demo

test: $(VENV)/.installed
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy
	$(VENV)/bin/lint-imports
	$(PY) -m pytest -q -n $(WORKERS) --dist loadfile

test-slow: $(VENV)/.installed
	$(PY) -m pytest -q -m slow

# The default suite while two CPU-bound processes keep both cores busy (RUNS=5 repeats it).
test-loaded: $(VENV)/.installed
	./scripts/test_loaded.sh

lint: $(VENV)/.installed
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy
	$(VENV)/bin/lint-imports

bench: $(VENV)/.installed
	$(VENV)/bin/clutternav bench scene
