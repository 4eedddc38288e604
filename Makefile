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

.PHONY: demo paper test sysdeps install bench clean-data help lock check-lerobot

help:
	@echo "make demo   run the pipeline on the demo tasks' simulated demonstrations (installs what is missing)"
	@echo "make paper  the pipeline on every task, then the paper's extra analyses and reports/paper.md (paper/dvc.yaml)"
	@echo "make test   run the test suite (installs what is missing)"
	@echo "make bench  run every benchmark and write bench/*.json"
	@echo "make lock   rewrite requirements.lock from the installed environment"
	@echo "make check-lerobot  load the LeRobot export of every task with LeRobot 0.4.4 and compare"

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

# pytest-xdist: one worker per core (2 on the CI machine halves the suite's wall time); a file's
# tests stay on one worker so its module fixtures are built once. TEST_WORKERS=0 runs serially.
TEST_WORKERS ?= auto
test: install
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadfile

# the quick tour: the stages of params.yaml demo.tasks (Stack and Weight Sort) and the shared
# tactile models; `make paper` runs every task
demo: install
	@git rev-parse --git-dir >/dev/null 2>&1 || { echo "make demo needs a git checkout (DVC tracks params and metrics with git)"; exit 1; }
	@start=$$(date +%s); \
	targets=$$($(BIN)/python -m stages.demo_targets) || exit 1; \
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/dvc repro $$targets || exit 1; \
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/python -m stages.summary || exit 1; \
	s=$$(( $$(date +%s) - start )); echo "make demo: $$((s / 60)) min $$((s % 60)) s wall time (dvc repro + summary; stages DVC found cached cost nothing)"

# the main pipeline, then paper/dvc.yaml: the analyses only the paper's tables need (the novel
# camera view, ...) and reports/paper.md beside the paper's numbers (docs/paper.md)
paper: install
	@git rev-parse --git-dir >/dev/null 2>&1 || { echo "make paper needs a git checkout (DVC tracks params and metrics with git)"; exit 1; }
	@start=$$(date +%s); \
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/dvc repro || exit 1; \
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/dvc repro paper/dvc.yaml || exit 1; \
	s=$$(( $$(date +%s) - start )); echo "make paper: $$((s / 60)) min $$((s % 60)) s wall time (stages DVC found cached cost nothing); the report: reports/paper.md"

bench: install
	@mkdir -p bench
	@for b in $$($(BIN)/python -c "from ocra.commands.bench import BENCHES; print(' '.join(BENCHES))"); do \
	  $(BIN)/ocra bench $$b --json bench/$$b.json || exit 1; done

lock: install
	$(BIN)/python .ci/lock.py

clean-data:
	rm -rf data metrics reports models

# ---------------------------------------------------------------- LeRobot round trip (docs/lerobot.md)
# lerobot 0.4.4 (the last release for Python 3.11) pins torch < 2.11, so it gets its own venv,
# installed with its own pins: pip takes torch 2.10.0 from PyPI (a CUDA build, ~4 GB with its
# nvidia-* wheels; it runs on the CPU). Its video decoder, torchcodec, loads FFmpeg's shared
# libraries from the system (Debian's `ffmpeg` package brings them).
# LEROBOT_DATA: the artifacts root to check (DATA/dataset, DATA/tactile_forces, DATA/raw, and
# DATA/lerobot/<task> when DVC's export_lerobot stage made it; else it is exported here first).
LEROBOT_VENV  := .venv-lerobot
LEROBOT_STAMP := $(LEROBOT_VENV)/.lerobot-installed
LEROBOT_DATA  ?= data
LEROBOT_OUT   ?= build/lerobot-check
LEROBOT_TASKS ?= $(shell $(BIN)/python -c "from pipeline.tasks import load_tasks; print(' '.join(load_tasks()))" 2>/dev/null)

$(LEROBOT_STAMP):
	@ldconfig -p | grep -q 'libavcodec\.so\.' || { \
	  if [ "$$(id -u)" = 0 ]; then (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq ffmpeg) >/dev/null || exit 1; \
	  else echo "LeRobot's video decoder needs FFmpeg's libraries; run:  sudo apt-get install -y ffmpeg"; exit 1; fi; }
	@test -x $(LEROBOT_VENV)/bin/python || $(PYTHON) -m venv $(LEROBOT_VENV)
	$(LEROBOT_VENV)/bin/python -m pip install -q lerobot==0.4.4
	@touch $(LEROBOT_STAMP)

check-lerobot: install $(LEROBOT_STAMP)
	@test -n "$(LEROBOT_TASKS)" || { echo "no tasks in params.yaml"; exit 1; }
	@mkdir -p $(LEROBOT_OUT); status=0; \
	for t in $(LEROBOT_TASKS); do \
	  src=$(LEROBOT_DATA)/lerobot/$$t; \
	  if [ ! -f $$src/meta/info.json ]; then src=$(LEROBOT_OUT)/$$t; \
	    $(BIN)/ocra export lerobot $(LEROBOT_DATA)/raw/$$t --data $(LEROBOT_DATA) --out $$src || exit 1; fi; \
	  rm -rf $(LEROBOT_OUT)/$$t.frames; \
	  $(LEROBOT_VENV)/bin/python tools/lerobot_roundtrip.py load $$src $(LEROBOT_OUT)/$$t.frames || exit 1; \
	  $(BIN)/python tools/lerobot_roundtrip.py compare $(LEROBOT_DATA)/dataset/$$t.zarr \
	    $(LEROBOT_DATA)/tactile_forces/$$t $(LEROBOT_OUT)/$$t.frames > $(LEROBOT_OUT)/$$t.txt || status=1; \
	  grep -v ' equal$$' $(LEROBOT_OUT)/$$t.txt | sed "s/^/$$t /"; \
	done; exit $$status
