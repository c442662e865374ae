# Two commands do all set-up on a fresh machine: `make demo` and `make test`.
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp
LOCK   := requirements/dev.lock
# pip-compile's flags for `make lock` (add --upgrade to move every pin to the newest release)
LOCK_FLAGS ?= --quiet --generate-hashes --strip-extras --allow-unsafe --no-emit-find-links --no-emit-index-url --no-emit-options

.PHONY: install lock demo test test-fast up bench lint clean

# Every dependency comes from the hash-checked lock (runtime + dev + otel + ray + the CPU build of
# torch==2.13.0, pinned exactly: a range pulls a multi-GB CUDA build); the project itself is installed
# last, editable and without dependencies. README: Reproducible installs.
$(STAMP): pyproject.toml $(LOCK)
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --require-hashes -r $(LOCK)
	$(PY) -m pip install -q --no-deps -e .
	touch $(STAMP)

install: $(STAMP)

# Re-resolve the three locks after changing pyproject.toml's dependencies (reads the package indexes):
# dev.lock first, then runtime.lock (the Docker images) and pytorch-cpu.lock within its pins.
lock: install
	$(VENV)/bin/pip-compile $(LOCK_FLAGS) --extra dev --extra otel --extra torch --extra ray -o $(LOCK) pyproject.toml
	$(VENV)/bin/pip-compile $(LOCK_FLAGS) -c $(LOCK) -o requirements/runtime.lock pyproject.toml
	$(VENV)/bin/pip-compile $(LOCK_FLAGS) -c $(LOCK) -o requirements/pytorch-cpu.lock requirements/pytorch-cpu.in

demo: install
	$(VENV)/bin/reoi demo

test: install
	$(VENV)/bin/python -m pytest

test-fast: install
	$(VENV)/bin/python -m pytest -m "not e2e and not slow"

up: install
	$(VENV)/bin/reoi up

clean:
	rm -rf out/demo .pytest_cache
