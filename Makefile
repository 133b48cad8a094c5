# The two commands of the README. Each creates .venv if missing and installs the project into it.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
OUT     ?= out/demo

.PHONY: test demo validate lint bench clean clean-numba

$(BIN)/python:
	$(PY) -m venv $(VENV)

PLUGIN  := tests/plugin_example

# the example plugin (tests/test_plugins.py) is a distribution of its own, installed as a
# lab's would be; built offline by the test extra's setuptools
# tests/foxglove_cdr: Foxglove's own IDL parser and CDR reader (npm, pinned by its lock file),
# the second reader of the CDR channels (tests/runtime/test_wire.py)
FOXGLOVE_CDR := tests/foxglove_cdr

$(STAMP): pyproject.toml $(PLUGIN)/pyproject.toml $(wildcard $(PLUGIN)/rpoemu_example_plugin/*) \
		$(FOXGLOVE_CDR)/package-lock.json | $(BIN)/python
	$(BIN)/pip install --upgrade pip >/dev/null
	$(BIN)/pip install -e '.[all,test]'
	$(BIN)/pip install --no-build-isolation --no-deps --force-reinstall $(PLUGIN)
	npm ci --prefix $(FOXGLOVE_CDR) --no-audit --no-fund --loglevel=error
	touch $(STAMP)

# the report test drives Debian's Chromium (Playwright with that executable: no download)
SUDO    := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

test: $(STAMP)
	@command -v chromium >/dev/null || { $(SUDO) apt-get update && \
		$(SUDO) apt-get install -y --no-install-recommends chromium; }
	@command -v systemd-analyze >/dev/null || { $(SUDO) apt-get update && \
		$(SUDO) apt-get install -y --no-install-recommends systemd; }
	$(BIN)/ruff check rpoemu tests bench examples
	$(BIN)/lint-imports
	$(BIN)/pytest

demo: $(STAMP)
	$(BIN)/rpoemu run examples/vbar_demo.oem --attitude examples/vbar_demo.aem --out $(OUT)/session.mcap

validate: $(STAMP)
	$(BIN)/rpoemu validate base --plots $(OUT)/base --json-out $(OUT)/base/summary.json
	$(BIN)/rpoemu validate stewart --plots $(OUT)/stewart --json-out $(OUT)/stewart/summary.json

lint: $(STAMP)
	$(BIN)/ruff check rpoemu tests bench examples
	$(BIN)/lint-imports

bench: $(STAMP)
	$(BIN)/python bench/bench_base_step.py
	$(BIN)/python bench/bench_coupled_step.py
	$(BIN)/python bench/bench_preflight.py
	$(BIN)/python bench/bench_session.py
	$(BIN)/python bench/bench_analyze.py
	$(BIN)/python bench/bench_secure.py
	$(BIN)/python bench/bench_viz.py
	$(BIN)/python bench/bench_sweep.py

clean:
	rm -rf $(VENV) out .pytest_cache

# numba's cache is keyed by the kernels' sources (rpoemu/kernel_cache.py), so an edit
# recompiles by itself; this empties it anyway (to measure a first run's compile time)
clean-numba:
	find rpoemu -name '*.nbi' -delete -o -name '*.nbc' -delete
	rm -rf rpoemu/__pycache__/numba-*
