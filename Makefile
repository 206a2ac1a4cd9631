# The two commands of the README's Quick start both go through `setup`, which builds .venv from the
# pinned requirements and compiles the MPC solver with SCons. Re-running is cheap: it is stamp-guarded.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: setup sim test lint bench clean
setup: $(STAMP)
	$(BIN)/scons -Q -j2

$(STAMP): requirements.txt pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q -r requirements.txt
	$(BIN)/pip install -q --no-deps --no-build-isolation -e .
	touch $(STAMP)

sim: setup
	$(BIN)/longpilot sim $(ARGS)

test: setup
	$(BIN)/python -m tests.run_all $(ARGS)

lint: setup
	$(BIN)/ruff check .

bench: setup
	$(BIN)/pip install -q --no-build-isolation -e '.[bench]'
	for b in bench/*.py; do $(BIN)/python $$b; done

clean:
	rm -rf build .sconsign.dblite
