# Two commands do everything: `make demo` (the main job) and `make test` (the tests).
# Each installs what is missing first: Debian packages, a .venv, and ocra with its dev extras.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.ocra-installed
# Debian packages: open3d needs libusb; MuJoCo renders offscreen through Mesa (EGL or OSMesa).
SYS_PKGS := libusb-1.0-0 libegl1 libegl-mesa0 libgl1-mesa-dri libosmesa6
# Extra pip options for torch, e.g. PyTorch's CPU wheel index on machines without a local wheel.
TORCH_PIP_OPTS ?=

export MUJOCO_GL ?= egl
export PYTHONHASHSEED := 0

.PHONY: demo test sysdeps install bench clean-data help lock

help:
	@echo "make demo   run the default pipeline on simulated demonstrations (installs what is missing)"
	@echo "make test   run the test suite (installs what is missing)"
	@echo "make bench  run every benchmark and write bench/*.json"
	@echo "make lock   rewrite requirements.lock from the installed environment"

sysdeps:
	@missing=""; for p in $(SYS_PKGS); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ]; then \
	    echo "installing Debian packages:$$missing"; \
	    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing) >/dev/null || exit 1; \
	  else \
	    echo "ocra needs these Debian packages:$$missing"; \
	    echo "run:  sudo apt-get install -y$$missing"; exit 1; \
	  fi; \
	fi

# requirements.lock pins every package ocra[dev] pulls in (`make lock` regenerates it; docs/scale.md)
$(STAMP): pyproject.toml requirements.lock
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q $(TORCH_PIP_OPTS) torch==2.13.0
	$(BIN)/python -m pip install -q -e '.[dev]' -c requirements.lock
	@touch $(STAMP)

install: sysdeps $(STAMP)

test: install
	$(BIN)/python -m pytest -q

demo: install
	@git rev-parse --git-dir >/dev/null 2>&1 || { echo "make demo needs a git checkout (DVC tracks params and metrics with git)"; exit 1; }
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/dvc repro
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/python -m stages.summary

bench: install
	@mkdir -p bench
	@for b in $$($(BIN)/python -c "from ocra.commands.bench import BENCHES; print(' '.join(BENCHES))"); do \
	  $(BIN)/ocra bench $$b --json bench/$$b.json || exit 1; done

lock: install
	$(BIN)/python .ci/lock.py

clean-data:
	rm -rf data metrics reports models
