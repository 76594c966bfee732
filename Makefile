# integroute — one target per stage; `make demo` and `make test` set everything up themselves.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
CLI := $(VENV)/bin/integroute
STAMP := $(VENV)/.integroute-installed
SCENARIO ?= data/scenarios/helsinki.toml
STAGES := city terrain scene nodes sky atlas lte integrity route report
# Optional overrides for route/report: START=lat,lon TARGET=lat,lon DEPART=ISO-8601
OVERRIDES := $(if $(START),--set trip.start=$(START)) $(if $(TARGET),--set trip.target=$(TARGET)) \
             $(if $(DEPART),--set trip.departure_utc=$(DEPART))

.PHONY: setup syslibs browser test lint bench validate-lte mutation demo sweep clean $(STAGES)

setup: syslibs $(STAMP)

# Open3D needs libusb-1.0 at import time; the report's screenshot test needs chromium.
APT_INSTALL = (apt-get install -y -q $(1) >/dev/null 2>&1 || \
               (apt-get update -q >/dev/null && apt-get install -y -q $(1) >/dev/null))
syslibs:
	@if ! ldconfig -p | grep -q 'libusb-1.0.so.0'; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "installing system library libusb-1.0-0 (needed by Open3D)"; \
	    $(call APT_INSTALL,libusb-1.0-0); \
	  else \
	    echo "error: Open3D needs the system library libusb-1.0-0; install it (e.g. 'sudo apt-get install libusb-1.0-0')" >&2; exit 1; \
	  fi; \
	fi

# Debian chromium renders the HTML report in the screenshot test (optional outside CI).
browser:
	@if ! command -v chromium >/dev/null; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "installing chromium (report screenshot test)"; $(call APT_INSTALL,chromium); \
	  else echo "note: chromium is not installed; the report screenshot test will skip"; fi; \
	fi

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev]'
	@touch $(STAMP)

test: setup browser
	$(PY) -m pytest -q -rs

lint: setup
	$(VENV)/bin/ruff check .

bench: setup
	$(PY) -m bench

# Mutation testing of the pure-Python science (minutes; not part of make test)
mutation: setup
	$(PY) -m pip install -q 'mutmut==3.8.1'
	$(PY) -m bench mutation

# LTE channel vs Sionna RT (own venv; Debian libllvm19 for Dr.Jit's CPU backend: LLVM 15 crashes)
validate-lte: setup
	@ldconfig -p | grep -q 'libLLVM-19.so' || (apt-get update -q >/dev/null && \
	  apt-get install -y -q libllvm19 >/dev/null)
	@test -x .venv-sionna/bin/python || ($(PYTHON) -m venv .venv-sionna && \
	  .venv-sionna/bin/pip install -q 'sionna-rt==2.2.0')
	$(PY) -m bench.lte_vs_sionna

$(STAGES): setup
	$(CLI) run $@ --scenario $(SCENARIO) $(OVERRIDES)

# Departure sweep: every departure over WINDOW at STEP (one integrity window, one search each)
WINDOW ?= 2h
STEP ?= 1min
sweep: setup
	$(CLI) run report --scenario $(SCENARIO) --set route.departure_window=$(WINDOW) \
	  --set route.departure_step=$(STEP) $(OVERRIDES)

demo: setup
	$(CLI) demo --scenario data/scenarios/helsinki.toml $(OVERRIDES)

clean:
	rm -rf cache reports
