# Two entry points: `make demo` and `make test`. Each creates .venv on first use.
VENV := .venv
PY := $(VENV)/bin/python
export MUJOCO_GL ?= egl
export NO_MKDOCS_2_WARNING ?= 1  # mkdocs-material's banner about its successor, on every build
WORKERS ?= 2  # pytest-xdist workers of `make test` (0: one process; each test server draws its own loopback address)

$(VENV)/.installed: pyproject.toml scripts/setup.sh
	./scripts/setup.sh

.PHONY: setup demo test test-slow test-loaded lint bench docs docs-build
setup: $(VENV)/.installed

demo: $(VENV)/.installed
	$(VENV)/bin/clutternav demo

test: $(VENV)/.installed
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy
	$(VENV)/bin/lint-imports
	$(VENV)/bin/mkdocs build --strict --quiet
	$(PY) -m pytest -q -n $(WORKERS) --dist loadfile --durations=15

test-slow: $(VENV)/.installed
	$(PY) -m pytest -q -m slow
	HYPOTHESIS_PROFILE=large $(PY) -m pytest -q tests/test_fuzz.py  # the fuzz suite's large budget

# The default suite while two CPU-bound processes keep both cores busy (RUNS=5 repeats it).
test-loaded: $(VENV)/.installed
	./scripts/test_loaded.sh

lint: $(VENV)/.installed
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy
	$(VENV)/bin/lint-imports

bench: $(VENV)/.installed
	$(VENV)/bin/clutternav bench scene

# The documentation site: `make docs` serves it on http://127.0.0.1:8000 (reloads on edits);
# `make docs-build` is the strict build `make test` runs (a broken link or anchor fails it).
docs: $(VENV)/.installed
	$(VENV)/bin/mkdocs serve

docs-build: $(VENV)/.installed
	$(VENV)/bin/mkdocs build --strict --quiet
