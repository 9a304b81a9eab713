# Set-up and the two quick-start jobs. `make demo` and `make test` work on a fresh clone.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
# CPU build of PyTorch (the machine's wheel); the package itself only asks for a version range.
TORCH_PIN := torch==2.13.0

.PHONY: setup gl cxx demo test morphologies clean

$(BIN)/tbench: pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q $(TORCH_PIN)
	$(BIN)/pip install -q -e '.[dev]'
	touch $@

setup: $(BIN)/tbench gl cxx

# Offscreen rendering (MUJOCO_GL=egl, or osmesa) needs Mesa's EGL and GL; install them if absent.
gl:
	@if ldconfig -p | grep -q 'libEGL.so.1' && ldconfig -p | grep -q 'libGL.so.1'; then :; \
	elif command -v apt-get >/dev/null; then \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libegl1 libgl1 libegl-mesa0 libosmesa6; \
	else echo "warning: no EGL/GL found and no apt-get: rendering tests will fail" >&2; fi

# torch.compile's CPU kernels (`tbench train --compile`, its tests) need a C++ compiler; install g++ if absent.
cxx:
	@if command -v g++ >/dev/null || command -v c++ >/dev/null || command -v clang++ >/dev/null; then :; \
	elif command -v apt-get >/dev/null; then \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq g++; \
	else echo "warning: no C++ compiler and no apt-get: --compile and its tests will fail" >&2; fi

demo: setup
	$(BIN)/tbench generate --bars 3 --out my_models

test: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
	$(BIN)/pytest -q -W error::DeprecationWarning

morphologies: setup
	$(BIN)/tbench generate --bars 3,4,5 --out morphologies
	$(BIN)/tbench generate --bars 3,4,5 --physics v0 --out morphologies/v0

clean:
	rm -rf $(VENV) runs .pytest_cache .ruff_cache
