# Two commands do all the set-up on a fresh Debian 12 machine with Python 3.11:
#   make run    the main job on the shipped sample
#   make test   the whole test suite
# Both create or reuse .venv, install what is missing, and can be run again at no cost.

SHELL := /bin/bash
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
APT_PACKAGES := libegl1 libgl1 libegl-mesa0
# Reinstall the package whenever a file it ships changes.
PACKAGE_FILES := $(shell find ego_pose_ros scripts config resource -type f -not -name '*.pyc' \
                   -not -path '*/__pycache__/*' 2>/dev/null) setup.py setup.cfg package.xml
export MUJOCO_GL := egl
export AMENT_PREFIX_PATH := $(CURDIR)/$(VENV)
export PYTHONDONTWRITEBYTECODE := 1

.PHONY: run inspect test setup system-packages clean

SAMPLES := $(wildcard bags/samples/take_*)

run: setup
	$(BIN)/ego_pose run --out out/run

inspect: setup
	@mkdir -p out
	$(BIN)/ego_pose inspect-motion ego_pose_ros/data/cmu/*.bvh
	$(BIN)/ego_pose inspect-motion ego_pose_ros/data/cmu/07_12.bvh --json > out/07_12.json
	$(BIN)/ego_pose inspect-motion ego_pose_ros/data/cmu/08_01.bvh --render out/08_01.mp4
	@for take in $(SAMPLES); do \
	  $(BIN)/ego_pose inspect-recording $$take --frames 0,45,90,135 --png-dir out/frames \
	    || exit 1; done
	@echo "wrote out/07_12.json, out/08_01.mp4 and camera frames in out/frames/"

test: setup
	$(BIN)/python -m pytest test

setup: system-packages $(VENV)/.installed

# Debian packages for MuJoCo's off-screen rendering (EGL); installed only when missing.
system-packages:
	@missing=""; for p in $(APT_PACKAGES); do \
	  dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q "install ok installed" \
	    || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  sudo=""; [ "$$(id -u)" -eq 0 ] || sudo="sudo"; \
	  echo "installing Debian packages:$$missing"; \
	  $$sudo apt-get update && $$sudo apt-get install -y --no-install-recommends $$missing; \
	fi

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(VENV)/.requirements: requirements.txt | $(BIN)/python
	$(BIN)/pip install --disable-pip-version-check -r requirements.txt
	touch $@

$(VENV)/.installed: $(VENV)/.requirements $(PACKAGE_FILES)
	$(BIN)/pip install --disable-pip-version-check --no-deps --force-reinstall .
	touch $@

clean:
	rm -rf $(VENV) build install log out *.egg-info
