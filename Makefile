# Development set-up is two commands: `make demo` and `make test` (see README.md). Both install
# .venv from the lock, requirements/dev.lock: every runtime and development package pinned to a
# version and a hash, so that the checks run with the tools they were last checked with.
# Library users install with `pip install egonemo` (pyproject.toml's ranges), not from here.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
LOCK   := requirements/dev.lock
LOCK_IN := requirements/lock.in
STAMP  := $(VENV)/.egonemo-locked
# The lock is resolved for this interpreter and platform (the CPU wheel of torch is cp311).
LOCK_PYTHON   := 3.11
LOCK_PLATFORM := x86_64-manylinux_2_28
# Where the CPU build of torch that the lock pins is found: pip's own find-links where this
# machine's pip has one (a local folder of wheels), else PyTorch's index page of CPU wheels.
# Override with `make setup TORCH_FIND_LINKS=...`.
TORCH_FIND_LINKS ?= $(or $(PIP_FIND_LINKS),$(shell $(PYTHON) -m pip config get global.find-links 2>/dev/null),https://download.pytorch.org/whl/cpu/torch/)
UV      := $(BIN)/uv
UV_ARGS := --python $(BIN)/python --find-links $(TORCH_FIND_LINKS)
COMPILE := $(UV) pip compile pyproject.toml $(LOCK_IN) --extra dev --generate-hashes \
	--python-version $(LOCK_PYTHON) --python-platform $(LOCK_PLATFORM) \
	--find-links $(TORCH_FIND_LINKS) --custom-compile-command "make lock" --quiet
CHECKED := src tests benchmarks
# Test workers: pytest-xdist's processes, one a core (`make test WORKERS=0` runs in-process).
WORKERS ?= auto
PYTEST_ENV := NUMBA_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MPLBACKEND=Agg

.PHONY: setup demo test lint typecheck pytest lock lock-check test-latest clean

setup: $(STAMP)

# A fresh venv, uv (pinned, hash-checked against the lock) into it, then exactly the lock's
# packages and egonemo itself, editable and without build isolation (so nothing unlocked is
# fetched). uv pip sync removes whatever the lock does not name.
$(STAMP): $(LOCK) pyproject.toml
	@$(PYTHON) -c 'import sys; v = "%d.%d" % sys.version_info[:2]; sys.exit(0 if v == "$(LOCK_PYTHON)" else "$(LOCK) is resolved for Python $(LOCK_PYTHON); $(PYTHON) is Python " + v + ": run make with PYTHON=python$(LOCK_PYTHON)")'
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	awk '/^uv==/{p=1} p&&/^ *#/{exit} p' $(LOCK) > $(VENV)/uv-requirement.txt
	$(BIN)/python -m pip install --quiet --no-deps --require-hashes -r $(VENV)/uv-requirement.txt
	$(UV) pip sync $(UV_ARGS) --require-hashes $(LOCK)
	$(UV) pip install $(UV_ARGS) --no-deps --no-build-isolation -e .
	touch $(STAMP)

demo: setup
	$(BIN)/egonemo demo

lint: setup
	$(BIN)/ruff check $(CHECKED)
	$(BIN)/ruff format --check $(CHECKED)

typecheck: setup
	$(BIN)/mypy

pytest: setup
	$(PYTEST_ENV) $(BIN)/python -m pytest -n $(WORKERS)

test: lock-check lint typecheck pytest

# Refresh the lock: the newest releases that pyproject.toml and requirements/lock.in allow.
lock: setup
	$(COMPILE) --upgrade -o $(LOCK)

# Fails when the lock no longer satisfies pyproject.toml or requirements/lock.in: resolving again
# while keeping the lock's pins (uv prefers the versions already in the output file) must give
# the lock back unchanged.
lock-check: setup
	cp $(LOCK) $(VENV)/lock-check.txt
	$(COMPILE) -o $(VENV)/lock-check.txt
	@diff -u $(LOCK) $(VENV)/lock-check.txt || { echo "$(LOCK) is stale against pyproject.toml or $(LOCK_IN): run make lock"; exit 1; }

# The same checks with the newest releases that pyproject.toml allows (not in CI): shows an
# upstream break before `make lock` takes it in. torch stays at the lock's CPU build (the newest
# torch on the default index is a several-GB CUDA build).
LATEST := .venv-latest
test-latest: setup
	rm -rf $(LATEST)
	$(PYTHON) -m venv $(LATEST)
	grep -E '^torch==' $(LOCK) | cut -d' ' -f1 > $(LATEST)/torch-constraint.txt
	$(UV) pip install --python $(LATEST)/bin/python --find-links $(TORCH_FIND_LINKS) \
		--upgrade --constraint $(LATEST)/torch-constraint.txt -e ".[dev]"
	$(LATEST)/bin/ruff check $(CHECKED)
	$(LATEST)/bin/ruff format --check $(CHECKED)
	$(LATEST)/bin/mypy
	$(PYTEST_ENV) $(LATEST)/bin/python -m pytest -n $(WORKERS)

clean:
	rm -rf $(VENV) $(LATEST) .pytest_cache .mypy_cache .ruff_cache
