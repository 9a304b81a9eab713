# Set-up and the two quick-start jobs. `make demo` and `make test` work on a fresh clone.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
# CPU build of PyTorch (the machine's wheel); the package itself only asks for a version range.
TORCH_PIN := torch==2.13.0

.PHONY: setup demo test lint morphologies clean

$(BIN)/tbench: pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q $(TORCH_PIN)
	$(BIN)/pip install -q -e '.[dev]'
	touch $@

setup: $(BIN)/tbench

demo: setup
	$(BIN)/tbench generate --bars 3 --out runs/demo

test: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/pytest -q

morphologies: setup
	$(BIN)/tbench generate --bars 3,4,5 --out morphologies

clean:
	rm -rf $(VENV) runs .pytest_cache .ruff_cache
