# The two commands of the README:
#   make run    the main job: the cart-pole graph on the embedded DDS middleware, shipped model
#   make test   install what the tests need and run them
# Both set up a virtual environment in .venv on first use (CPU PyTorch 2.13.0 first,
# so that no multi-GB CUDA build is pulled in).

VENV ?= .venv
PY := $(VENV)/bin/python
PYTEST_ARGS ?=

.PHONY: run test install clean

$(VENV)/.installed: setup.py
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet torch==2.13.0
	$(PY) -m pip install --quiet -e '.[test]'
	touch $@

install: $(VENV)/.installed

run: $(VENV)/.installed
	$(VENV)/bin/quattro launch cartpole --json

test: $(VENV)/.installed
	$(PY) -m pytest -q $(PYTEST_ARGS) test

clean:
	rm -rf $(VENV) build *.egg-info
