# Two commands do all set-up on a fresh machine: `make run` and `make test`.
# Every target is idempotent: stamps under .stamps/ record what is already built.
SHELL := /bin/bash
PY ?= python3
VENV := $(CURDIR)/.venv
VPY := $(VENV)/bin/python
STAMPS := .stamps

# The ament_python packages of the workspace, installed editable into the venv too (their
# console scripts aps-run, aps-bag, ... and `python -m <pkg>.<node>` as the harness runs them).
ROS_PY_PKGS := aps_common aps_plant aps_cgm aps_controller aps_pump aps_bringup aps_study aps_design aps_viz $(notdir $(wildcard ros2_ws/src/aps_bag))

.PHONY: all venv ros oref0 pkgs run test lint soak clean designs study studies foxglove-check fuzz

all: pkgs

# Installer: uv (from PyPI, pinned; 3-5x faster than pip on the ROS wheels), pip when uv
# cannot be had (no network to PyPI's files, an unsupported platform). UV=0 forces pip.
UV_VERSION := 0.13.8
UV ?= 1
# Expanded when a recipe runs, i.e. after the venv exists: uv if the venv step installed it.
# uv installs with --compile-bytecode, as pip does by default: without .pyc files every Python
# process (each node, CLI, Dask worker) compiles the modules it imports from source, ~3.5 s of
# CPU for rclpy + numpy + scipy + cvxpy + pandas, and where PYTHONDONTWRITEBYTECODE is set (as on
# the CI machine) that is paid again by every process, hundreds of times in `make test`.
PIP_INSTALL = $(if $(and $(filter 1,$(UV)),$(wildcard $(VENV)/bin/uv)),$(VENV)/bin/uv pip install --compile-bytecode --python $(VPY),$(VPY) -m pip install)
# With uv the venv is made without pip (ensurepip alone cost 5 s of CPU, a fifth of the set-up
# before the build) and uv goes into it through the interpreter's own pip (`pip --python`, pip
# >= 22.3); without such a pip, the venv gets pip and pip installs uv. Without uv, pip installs
# everything.
HAVE_UV = $(VENV)/bin/uv --version 2>/dev/null | grep -q '$(UV_VERSION)'
$(STAMPS)/venv: requirements.txt offline/pyproject.toml offline/setup.py
	@mkdir -p $(STAMPS)
	@if [ "$(UV)" = 1 ]; then \
	  test -x $(VPY) || $(PY) -m venv --without-pip $(VENV); \
	  $(HAVE_UV) || $(PY) -m pip --python $(VPY) install -q uv==$(UV_VERSION) 2>/dev/null \
	    || { $(VPY) -m ensurepip -q && $(VPY) -m pip install -q uv==$(UV_VERSION); } || true; \
	fi
	@if [ "$(UV)" = 1 ] && $(HAVE_UV); then \
	  echo "installing requirements.txt with uv $(UV_VERSION)"; \
	  $(VENV)/bin/uv pip install --compile-bytecode --python $(VPY) -q -r requirements.txt -e offline; \
	else \
	  echo "uv unavailable: installing requirements.txt with pip"; \
	  test -x $(VPY) || $(PY) -m venv $(VENV); \
	  $(VPY) -m pip --version >/dev/null 2>&1 || $(VPY) -m ensurepip -q; \
	  $(VPY) -m pip install -q -r requirements.txt && $(VPY) -m pip install -q -e offline; \
	fi
	@touch $@

venv: $(STAMPS)/venv

# ROS 2 workspace: colcon build of ros2_ws/src (+ interface packages into the venv prefix).
# Sources only: pip's and colcon's by-products (egg-info, __pycache__) must not make the next
# call rebuild.
ROS_SOURCES := $(shell find ros2_ws/src -type f -not -path '*/__pycache__/*' -not -path '*.egg-info/*')
$(STAMPS)/ros: $(STAMPS)/venv tools/build_ros.sh $(ROS_SOURCES)
	bash tools/build_ros.sh
	@touch $@

ros: $(STAMPS)/ros

# Issue 22: OpenAPS oref0 0.7.1 from npm, pinned by tools/oref0/package-lock.json (the oref0
# and oref1 policies of aps-study run it through tools/oref0/worker.js).
$(STAMPS)/oref0: tools/oref0/package.json tools/oref0/package-lock.json
	@mkdir -p $(STAMPS)
	cd tools/oref0 && npm ci --no-audit --no-fund --ignore-scripts --loglevel=error
	@touch $@

oref0: $(STAMPS)/oref0

$(STAMPS)/pkgs: $(STAMPS)/ros $(foreach p,$(ROS_PY_PKGS),ros2_ws/src/$(p)/setup.py)
	$(PIP_INSTALL) -q --no-deps --no-build-isolation $(foreach p,$(ROS_PY_PKGS),-e ros2_ws/src/$(p))
	@# uv compiles only what it installs: the editable packages' sources and the interface
	@# package the ROS build installed into the venv get their .pyc files here (a source edited
	@# later is recompiled in memory, its .pyc being stale).
	$(VPY) -m compileall -q offline/src ros2_ws/src \
	  "$$($(VPY) -c 'import sysconfig; print(sysconfig.get_path("purelib"))')/aps_msgs" >/dev/null
	@touch $@

# Everything: the venv, the workspace, the packages and oref0 (for the oref policies).
pkgs: $(STAMPS)/pkgs $(STAMPS)/oref0

# The main job: the paper's offline results, then one simulated day of the node graph,
# periodic and self-triggered side by side (runs/latest is the self-triggered run). It needs
# no oref0 (only aps-study's oref policies do): not installed for it.
run: $(STAMPS)/pkgs
	$(VENV)/bin/aps-offline reproduce --config offline/configs/paper.yaml --out runs/offline
	$(VENV)/bin/aps-run --config offline/configs/paper.yaml --scenario scenarios/paper_day.yaml \
		--policy self-triggered --steps 288 --compare --out runs/latest
	$(VENV)/bin/aps-bag count runs/latest/bag

# Issue 10: per-patient identification and designs (designs/), then the clinical study, announced
# and unannounced (results/clinical/*: the committed files the docs quote). STUDY_DAYS=7 default.
STUDY_DAYS ?= 7
# Unannounced: 2 days and no bb (without announcements bb is basal) to fit the time budget.
UNANNOUNCED_DAYS ?= 2
# Issue 21: the Pareto study (transmissions/day against TIR, time < 70, detection delay). The
# committed results/clinical/pareto is a 10-patient x 2-day subset (its study.json names the
# command); the issue's full size is PARETO_PATIENTS=all PARETO_DAYS=7.
PARETO_PATIENTS ?= adolescent\#001,adolescent\#004,adolescent\#007,adolescent\#010,adult\#003,adult\#006,adult\#009,child\#002,child\#005,child\#008
PARETO_DAYS ?= 2
PARETO_POLICIES ?= periodic,fixed-2,fixed-3,fixed-4,fixed-6,fixed-8,fixed-12,self-triggered,self-triggered+guard,adaptive,adaptive+guard,bb,basal
# Issue 22: OpenAPS oref0/oref1 (a Node decision every 5 min, ~40 ms CPU each: 12 s per
# patient-day) on OREF_DAYS announced days, paired with our policies on the same days
# (announced_oref_days), and on UNANNOUNCED_DAYS unannounced ones.
OREF_DAYS ?= 1
# On a shared 2-core machine the 30-patient oref runs did not fit the time budget: 12 patients
# (#001-#003 of each group and the four worst of issue 22); OREF_PATIENTS=all for the cohort.
# Unannounced (2 days each): #001 of each group only, for the same reason.
OREF_UNANNOUNCED_PATIENTS ?= adolescent\#001,adult\#001,child\#001
OREF_PATIENTS ?= adolescent\#001,adolescent\#002,adolescent\#003,adolescent\#007,adult\#001,adult\#002,adult\#003,adult\#009,child\#001,child\#002,child\#003,child\#008
designs: pkgs
	$(VENV)/bin/aps-design identify --patient all --out designs

study: pkgs
	$(VENV)/bin/aps-study --days $(STUDY_DAYS) --out results/clinical/announced
	$(VENV)/bin/aps-study --days $(UNANNOUNCED_DAYS) --no-announce \
		--policies periodic,self-triggered,adaptive,basal --out results/clinical/unannounced
	$(VENV)/bin/aps-study --days $(OREF_DAYS) --policies self-triggered \
		--patients '$(OREF_PATIENTS)' --out results/clinical/announced_oref_days
	$(VENV)/bin/aps-study --days $(OREF_DAYS) --policies oref1 --patients '$(OREF_PATIENTS)' \
		--out results/clinical/oref/announced
	$(VENV)/bin/aps-study --days $(UNANNOUNCED_DAYS) --no-announce --policies oref1 \
		--patients '$(OREF_UNANNOUNCED_PATIENTS)' --out results/clinical/oref/unannounced
	$(VENV)/bin/aps-study --days $(OREF_DAYS) --policies oref0 --patients '$(OREF_PATIENTS)' \
		--out results/clinical/oref/announced_oref0
	$(VENV)/bin/python bench/bench_study.py --clinical --from results/clinical/announced/study.json
	$(VENV)/bin/python bench/bench_study.py --clinical --json > results/clinical/bench_study.json
	$(VENV)/bin/aps-study --patients $(PARETO_PATIENTS) --days $(PARETO_DAYS) \
		--policies $(PARETO_POLICIES) --out results/clinical/pareto
	$(VENV)/bin/python tools/sensor_bound.py > results/clinical/sensor_bound.json
	$(VENV)/bin/python tools/clinical_report.py

# Issue 11: study files on the Dask engine. cohort_day (= aps-cohort's default run) into a
# resumable Parquet dataset, then its tables into docs/virtual_patients.md. The bigger studies
# (studies/cohort_week.yaml, studies/loss_sweep.yaml) run the same way: docs/studies.md.
studies: pkgs
	$(VENV)/bin/aps-study run studies/cohort_day.yaml --out results/studies/cohort_day
	$(VENV)/bin/aps-study report results/studies/cohort_day --into docs/virtual_patients.md

# Issue 24: Foxglove's own readers (@mcap/core, @foxglove/rosmsg, @foxglove/rosmsg2-serialization;
# versions pinned by the lockfile) for tests/test_foxglove.py: node tools/foxglove-check/decode.mjs.
FOXGLOVE_CHECK := tools/foxglove-check
$(STAMPS)/foxglove-check: $(FOXGLOVE_CHECK)/package.json $(FOXGLOVE_CHECK)/package-lock.json
	@mkdir -p $(STAMPS)
	cd $(FOXGLOVE_CHECK) && npm ci --ignore-scripts --no-audit --no-fund
	@touch $@

foxglove-check: $(STAMPS)/foxglove-check

lint: venv
	$(VENV)/bin/ruff check offline tests bench ros2_ws/src

# The test files run on two pytest-xdist workers, each file whole on one worker (its module
# fixtures made once); graph runs lease distinct ROS domains, so two run at once. TEST_WORKERS=0
# runs them in this process, one after another.
TEST_WORKERS ?= 2
test: pkgs lint foxglove-check
	APS_REQUIRE_ROS=1 $(VPY) -m pytest -q -n $(TEST_WORKERS) --dist loadfile tests

# Issue 19: the fuzz harness, FUZZ_EXAMPLES mutated inputs per target (each target in its own
# process: 5 s of CPU per input, 512 MiB over its set-up size); crashing inputs are kept in
# tests/fuzz_corpus/ (replayed by tests/test_fuzz.py in make test). Exit 1 on any crash.
FUZZ_EXAMPLES ?= 10000
FUZZ_SEED ?= 0
fuzz: pkgs
	$(VPY) tests/fuzz_harness.py --examples $(FUZZ_EXAMPLES) --seed $(FUZZ_SEED)

# The whole fault matrix N times in a row (a flaky fault test is a product bug).
N ?= 10
soak: pkgs
	bash tools/soak.sh $(N)

clean:
	rm -rf $(STAMPS) ros2_ws/build ros2_ws/install ros2_ws/log runs $(FOXGLOVE_CHECK)/node_modules
