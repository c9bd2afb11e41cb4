# Quick start: `make demo` runs the main job on the shipped sample, `make test` runs the tests.
# Both create (once) a local virtual environment in .venv with the package and its test extras.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint format bench clean clean-cache

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,plot]'
	$(BIN)/tightnav compile
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/tightnav demo

test: $(STAMP)
	$(BIN)/python -m pytest

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks scripts
	$(BIN)/ruff format --check src tests benchmarks scripts

format: $(STAMP)
	$(BIN)/ruff format src tests benchmarks scripts
	$(BIN)/ruff check --fix src tests benchmarks scripts

bench: $(STAMP)
	for f in benchmarks/bench_*.py; do $(BIN)/python $$f || exit 1; done

# Numba's on-disk cache does not follow calls across modules: after editing a compiled kernel
# that a kernel of another module calls, drop the caches (a fresh clone has none).
clean-cache:
	find src -path '*__pycache__*' \( -name '*.nbi' -o -name '*.nbc' \) -delete

clean: clean-cache
	rm -rf $(VENV) .pytest_cache .ruff_cache
