# hydroexo: build / test / run entry points. Everything lives in .venv/ (see tools/bootstrap.sh).
#   make setup        idempotent bootstrap of .venv (ROS 2 Jazzy from PyPI wheels, hydroexo_msgs, editable pkgs)
#   make test         setup, lint and types (make check), then the whole test suite (CI: .ci/run)
#                     (extra pytest args: PYTEST_ARGS="-k foo -x")
#   make check        ruff (lint) and mypy (types of model/, controllers/, ros/)
#   make test-fast    the tests that start no ROS process and run no long experiment (about a minute)
#   make run          setup, then the default experiment (extra args: ARGS="...")
#   make clean-venv   remove .venv and the build directories

SHELL := /bin/bash
ROOT := $(patsubst %/,%,$(dir $(abspath $(lastword $(MAKEFILE_LIST)))))
VENV_PY := .venv/bin/python
PYTEST_ARGS ?=
ARGS ?=

# Keep DDS discovery on loopback and ROS logs out of ~/.ros (override from the environment).
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export ROS_LOG_DIR ?= $(ROOT)/build/ros_log

CONTROL_PKG := src/hydroexo_control/hydroexo_control

.PHONY: setup test test-fast check run clean-venv

setup:
	@cd "$(ROOT)" && bash tools/bootstrap.sh

test: setup check
	cd "$(ROOT)" && $(VENV_PY) -m pytest -q tests $(PYTEST_ARGS)

test-fast: setup
	cd "$(ROOT)" && $(VENV_PY) -m pytest -q tests -m "not ros and not slow" $(PYTEST_ARGS)

check: setup
	cd "$(ROOT)" && .venv/bin/ruff check src tests tools && .venv/bin/mypy

run: setup
	@cd "$(ROOT)" && \
	if [ -f $(CONTROL_PKG)/bringup.py ]; then \
	  set -x; $(VENV_PY) -m hydroexo_control.bringup $(ARGS); \
	elif [ -f $(CONTROL_PKG)/experiments.py ]; then \
	  set -x; $(VENV_PY) -m hydroexo_control.experiments --scenario all $(ARGS); \
	else \
	  set -x; $(VENV_PY) -c "import hydroexo_control, hydroexo_sim; print('ok')" $(ARGS); \
	fi

clean-venv:
	cd "$(ROOT)" && rm -rf .venv build install log
