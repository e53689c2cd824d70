# The two-command quickstart: `make run` and `make test` (see README.md).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test lint bench clean lock

# Installs the exact versions of requirements.lock (hash-checked), then sfagents itself.
$(STAMP): pyproject.toml requirements.lock
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --require-hashes -r requirements.lock
	$(BIN)/python -m pip install --quiet --no-deps -e .
	touch $(STAMP)

# Regenerates requirements.lock from pyproject.toml with pip-tools (in its own virtualenv):
# versions already locked stay unless pyproject.toml rules them out; `make lock
# UPGRADE=--upgrade` moves every package to its newest allowed version.
TOOLS := .venv-tools
lock:
	test -x $(TOOLS)/bin/pip-compile || ($(PYTHON) -m venv $(TOOLS) && \
		$(TOOLS)/bin/python -m pip install --quiet pip-tools==7.7.0)
	$(TOOLS)/bin/pip-compile --quiet $(UPGRADE) --extra dev --extra tensorboard --extra gymnax --generate-hashes --strip-extras \
		--allow-unsafe --no-emit-index-url --no-emit-find-links \
		--output-file requirements.lock pyproject.toml

run: $(STAMP)
	$(BIN)/python -m launch.reproduce --scale=quick --workdir=runs/reproduce_quick

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/python -m pytest -n 2 --dist loadfile --no-loadscope-reorder

bench: $(STAMP)
	$(BIN)/python -m bench.env_throughput

clean:
	rm -rf $(VENV) runs
