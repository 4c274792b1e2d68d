# wbc — two commands on a fresh machine with only Python:
#   make demo   creates .venv, installs, runs the PUMA560 two-contact scenario
#   make test   creates .venv if needed and runs the whole test suite (ruff and mypy included)

PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
OUT    ?= out/demo

.PHONY: demo test lint browser bench clean help

help:
	@echo "make demo   - install and run the PUMA560 two-contact scenario (plots + replay in $(OUT))"
	@echo "make test   - install and run ruff, mypy and the whole test suite"
	@echo "make bench  - controller and plant benchmarks"

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[viz,test,dev,mujoco,ray]"
	$(BIN)/python -c "import wbc.kernels as k; k.warm_up()"  # compile the numba kernels once
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/wbc run puma560_two_contacts --out $(OUT)

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

# The browser tests need Chromium (Debian's package; no browser download).
browser:
	@command -v chromium >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = "0" ]; then \
	    echo "installing chromium (apt-get)"; \
	    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium) >/dev/null; \
	  else \
	    echo "chromium is missing: sudo apt-get install -y chromium"; exit 1; \
	  fi; }

test: $(STAMP) browser lint
	WBC_REQUIRE_BROWSER=1 $(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/python benchmarks/controller_tick.py
	$(BIN)/python benchmarks/plant_speed.py

clean:
	rm -rf $(VENV) out build dist .pytest_cache .ruff_cache test-artifacts
