# Two commands do all set-up on a fresh machine: `make run` and `make test`.
# Every target is idempotent: stamps under .stamps/ record what is already built.
SHELL := /bin/bash
PY ?= python3
VENV := $(CURDIR)/.venv
VPY := $(VENV)/bin/python
STAMPS := .stamps

.PHONY: all venv ros run test lint clean

all: venv

$(STAMPS)/venv: requirements.txt offline/pyproject.toml
	@mkdir -p $(STAMPS)
	@test -x $(VPY) || $(PY) -m venv $(VENV)
	$(VPY) -m pip install -q --upgrade pip
	$(VPY) -m pip install -q -r requirements.txt
	$(VPY) -m pip install -q -e offline
	@touch $@

venv: $(STAMPS)/venv

# ROS 2 workspace: colcon build of ros2_ws/src (+ interface packages into the venv prefix).
$(STAMPS)/ros: $(STAMPS)/venv tools/build_ros.sh $(shell find ros2_ws/src -type f -not -path '*/__pycache__/*')
	bash tools/build_ros.sh
	@touch $@

ros: $(STAMPS)/ros

run: venv
	$(VENV)/bin/aps-offline reproduce --config offline/configs/paper.yaml --out runs/offline

test: venv
	$(VENV)/bin/ruff check offline tests bench
	$(VPY) -m pytest -q tests

clean:
	rm -rf $(STAMPS) ros2_ws/build ros2_ws/install ros2_ws/log runs
