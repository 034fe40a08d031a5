# fm2plan — the README's two set-up commands are `make demo` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
PIP    := $(PY) -m pip
MISSION ?= configs/mount_washington.yaml

.PHONY: demo test bench golden install dev clean

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PIP) install --quiet --upgrade pip

# Stamps: reinstall only when pyproject.toml changes.
# byte-compiled once: a fresh `fm2plan run` then does not recompile its modules (machines with
# PYTHONDONTWRITEBYTECODE set never write them; 0.3-2 s of a demo run)
$(VENV)/.installed: pyproject.toml | $(PY)
	$(PIP) install --quiet -e .
	$(PY) -m compileall -q fm2plan
	touch $@

$(VENV)/.installed-dev: pyproject.toml | $(PY)
	$(PIP) install --quiet -e '.[dev]'
	$(PY) -m compileall -q fm2plan
	touch $@ $(VENV)/.installed

install: $(VENV)/.installed
dev: $(VENV)/.installed-dev

demo: $(VENV)/.installed
	$(VENV)/bin/fm2plan run $(MISSION) --overwrite
	@echo "outputs: $$($(VENV)/bin/fm2plan validate $(MISSION) --print-output-dir)"

test: $(VENV)/.installed-dev
	$(PY) -m pytest -q

# one table of every figure and its goal, written to benchmarks/results.{json,md} (~7 min;
# BENCH_ARGS=--quick for a smoke run); bench-readme copies results.json's table into README.md
BENCH_ARGS ?=
.PHONY: bench-readme
bench: $(VENV)/.installed-dev
	$(PY) benchmarks/run_all.py $(BENCH_ARGS)

bench-readme: | $(PY)
	$(PY) benchmarks/run_all.py --readme

golden: $(VENV)/.installed-dev
	$(PY) -m tests.golden --regenerate

clean:
	rm -rf $(VENV) build *.egg-info out .pytest_cache
