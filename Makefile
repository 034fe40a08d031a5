# fm2plan — the README's two set-up commands are `make demo` and `make test`; CI runs `make lint` too.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
PIP    := $(PY) -m pip
MISSION ?= configs/mount_washington.yaml

.PHONY: demo test lint bench golden install dev clean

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
	@out="$$($(VENV)/bin/fm2plan validate $(MISSION) --print-output-dir)"; echo "outputs: $$out"; \
	if [ -f "$$out/mission.html" ]; then echo "open in a browser: $$out/mission.html"; fi

test: $(VENV)/.installed-dev
	$(PY) -m pytest -q

# ruff (lint, then the format check), codespell and the import contracts of pyproject.toml
# (docs/CONTRACTS.md); all four run, and the target fails if any of them does. Fixes:
# `.venv/bin/ruff check --fix` and `.venv/bin/ruff format`.
LINT_PATHS  := fm2plan tests benchmarks scripts
SPELL_PATHS := fm2plan tests docs README.md benchmarks scripts
lint: $(VENV)/.installed-dev
	@status=0; \
	echo "== ruff check"; $(VENV)/bin/ruff check --output-format concise $(LINT_PATHS) || status=1; \
	echo "== ruff format --check"; $(VENV)/bin/ruff format --check --output-format concise $(LINT_PATHS) || status=1; \
	echo "== codespell"; $(VENV)/bin/codespell $(SPELL_PATHS) || status=1; \
	echo "== lint-imports"; PYTHONPATH=$(CURDIR) $(VENV)/bin/lint-imports || status=1; \
	exit $$status

# one table of every figure and its goal, written to benchmarks/results.{json,md} (~7 min;
# BENCH_ARGS=--quick for a smoke run); bench-readme copies results.json's table into README.md
BENCH_ARGS ?=
.PHONY: bench-readme readme-figures
# docs/mission.png and docs/viewer.png from a run of the demo (headless Chromium for the page)
readme-figures: $(VENV)/.installed-dev
	$(PY) scripts/readme_figures.py
bench: $(VENV)/.installed-dev
	$(PY) benchmarks/run_all.py $(BENCH_ARGS)

bench-readme: | $(PY)
	$(PY) benchmarks/run_all.py --readme

golden: $(VENV)/.installed-dev
	$(PY) -m tests.golden --regenerate

clean:
	rm -rf $(VENV) build *.egg-info out .pytest_cache .ruff_cache .grimp_cache .import_linter_cache
