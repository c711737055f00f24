# Set-up and entry points of surround_reid_ros. `make demo` and `make test` bootstrap
# everything into .venv on a machine with Python 3.11, gcc and cmake; re-running them
# rebuilds only what changed (stamp files under .venv/).

PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
VPY    := $(VENV)/bin/python
STAMPS := $(VENV)/.stamps
MSG_SRC := $(wildcard msg_defs/msg/*.msg) msg_defs/CMakeLists.txt msg_defs/package.xml tools/build_msgs.py
TF2_SRC := tools/tf2_msgs/msg/TFMessage.msg tools/tf2_msgs/CMakeLists.txt tools/tf2_msgs/package.xml tools/build_msgs.py
PKG_SRC := setup.py setup.cfg package.xml resource/surround_reid_ros $(wildcard params/*.yaml params/*/*) $(wildcard launch/*.py)
PYTEST_ARGS ?=

.PHONY: setup demo test test-unit lint bench-env clean distclean help

help:  ## list targets
	@grep -E '^[a-z]+:.*## ' $(MAKEFILE_LIST) | sed 's/:.*## /\t/'

setup: $(STAMPS)/msgs $(STAMPS)/tf2_msgs $(STAMPS)/package  ## create .venv, install deps, build msg_defs, install the package

demo: setup  ## run the main job on the built-in default
	$(VENV)/bin/surround-reid demo

test: setup  ## run the test suite: unit, ROS (DDS) and end-to-end tests (what CI runs)
	$(VPY) -m pytest $(PYTEST_ARGS)

test-unit: setup  ## the fast tests alone (test/unit: no DDS, no whole-graph runs)
	$(VPY) -m pytest -m unit test/unit $(PYTEST_ARGS)

lint: setup  ## ruff, the layers' import rules, the files generated from the parameters
	$(VENV)/bin/ruff check surround_reid_ros test tools launch setup.py
	$(VENV)/bin/lint-imports --no-logo
	$(VENV)/bin/surround-reid params --check

$(VPY):
	$(PYTHON) -m venv $(VENV)

$(STAMPS)/deps: requirements.txt | $(VPY)
	$(VPY) -m pip install --disable-pip-version-check -q -r requirements.txt
	@mkdir -p $(STAMPS) && touch $@

$(STAMPS)/msgs: $(STAMPS)/deps $(MSG_SRC)
	$(VPY) tools/build_msgs.py --src msg_defs --build build/msg_defs
	@touch $@

# tf2_msgs/TFMessage, which PyPI lacks (the sensor monitor's /tf_static); ROS installs have their own
$(STAMPS)/tf2_msgs: $(STAMPS)/deps $(TF2_SRC)
	$(VPY) tools/build_msgs.py --src tools/tf2_msgs --build build/tf2_msgs
	@touch $@

$(STAMPS)/package: $(STAMPS)/deps $(PKG_SRC)
	$(VPY) -m pip install --disable-pip-version-check -q --no-deps --no-build-isolation -e .
	@touch $@

bench-env: .venv-bench/.stamp  ## environment with OpenCV contrib trackers for eval-tracker comparisons

.venv-bench/.stamp: requirements-bench.txt setup.py
	test -x .venv-bench/bin/python || $(PYTHON) -m venv .venv-bench
	.venv-bench/bin/python -m pip install --disable-pip-version-check -q -r requirements-bench.txt
	.venv-bench/bin/python -m pip install --disable-pip-version-check -q --no-deps --no-build-isolation -e .
	@touch $@

clean:  ## remove build outputs (keeps .venv)
	rm -rf build *.egg-info $(STAMPS)/msgs $(STAMPS)/tf2_msgs $(STAMPS)/package

distclean: clean  ## remove .venv too
	rm -rf $(VENV) .venv-bench
