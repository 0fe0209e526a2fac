# robohm: `make demo` runs the sample jobs, `make test` runs the test suite.
# Both create .venv (Python >= 3.11) and install robohm with its dependencies first; `make test` lints (ruff) first.

SHELL := /bin/bash
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.robohm-installed
# Debian packages the Python wheels need at run time (open3d's rendering libraries), and the
# headless browser the test suite opens the report and the 3D viewer in.
SYSTEM_PACKAGES := libegl1 libgl1 libx11-6 libusb-1.0-0 chromium
SAMPLES := $(sort $(dir $(wildcard samples/*/Makefile)))
CURA_DEFINITIONS := /opt/cura/usr/share/cura/resources/definitions

.PHONY: demo test fuzz bench bench-peers venv system-deps clean

# the samples two at a time (the machine's two cores), each one's output printed whole when it ends
demo: $(STAMP)
	@$(MAKE) --no-print-directory -j2 --output-sync=target $(SAMPLES:samples/%/=demo-%)

demo-%: $(STAMP)
	@echo "== sample samples/$*/"; $(MAKE) --no-print-directory -C samples/$* ROBOHM=$(CURDIR)/$(BIN)/robohm

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/python -m pytest -q -n 2 --durations=15 --dist worksteal

# the fuzz suite with twenty times the cases of make test, drawn afresh each run
fuzz: $(STAMP)
	ROBOHM_FUZZ_SCALE=20 $(BIN)/python -m pytest -q tests/test_fuzz.py tests/test_fuzz_inputs.py -W ignore::UserWarning

bench: $(STAMP) bench-peers
	@set -e; for b in bench/*.py; do echo "== $$b"; $(BIN)/python $$b; done

# CuraEngine (Debian cura-engine) and its fdmprinter definitions (from Debian's cura package, not
# installed: only unpacked into /opt/cura) for bench/slicing.py's side-by-side figure; optional
bench-peers:
	@if command -v CuraEngine >/dev/null 2>&1 && [ -f $(CURA_DEFINITIONS)/fdmprinter.def.json ]; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	  echo "installing CuraEngine for bench/slicing.py"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq cura-engine && \
	  d=$$(mktemp -d) && (cd $$d && apt-get download -qq cura) && dpkg -x $$d/cura_*.deb /opt/cura && rm -rf $$d \
	  || echo "could not install CuraEngine: bench/slicing.py runs without the peer figure"; \
	else echo "CuraEngine not installed (as root: apt-get install cura-engine; see bench/slicing.py):" \
	  "bench/slicing.py runs without the peer figure"; fi

venv: $(STAMP)

$(STAMP): pyproject.toml | system-deps
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else 1)' || \
	  { echo "robohm needs Python >= 3.11; found $(PYTHON)"; exit 1; }
	@$(PYTHON) -c 'import ensurepip, venv' 2>/dev/null || { \
	  if [ "$$(id -u)" = 0 ]; then apt-get update -qq && apt-get install -y -qq python3-venv; \
	  else echo "Python's venv module is missing: run 'sudo apt-get install python3-venv'"; exit 1; fi; }
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test]'
	@touch $@

system-deps:
	@if command -v dpkg-query >/dev/null 2>&1; then \
	  missing=""; for p in $(SYSTEM_PACKAGES); do \
	    dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q "install ok installed" || missing="$$missing $$p"; \
	  done; \
	  if [ -n "$$missing" ]; then \
	    if [ "$$(id -u)" = 0 ]; then echo "installing system packages:$$missing"; \
	      apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing; \
	    else echo "robohm needs these Debian packages:$$missing"; \
	      echo "install them with: sudo apt-get install$$missing"; exit 1; fi; \
	  fi; \
	fi

clean:
	rm -rf $(VENV) samples/*/out samples/*/.robohm-cache samples/*/motion-list samples/*/out.failed samples/*/*/out samples/*/*/out.failed samples/*/*/.robohm-cache samples/quick-start/job
