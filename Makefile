# The two commands of the README:
#   make run    the main job: the cart-pole graph on the embedded DDS middleware, shipped model
#   make test   install what the tests need and run them
# Both set up a virtual environment in .venv on first use (CPU PyTorch first, so that no
# multi-GB CUDA build is pulled in), at the exact versions of constraints.txt.
#   make upgrade-check   the suite on the newest releases in $(UPGRADE_VENV); if it passes,
#                        constraints.txt is rewritten from them, to be reviewed as a diff

VENV ?= .venv
PY := $(VENV)/bin/python
PYTEST_ARGS ?=
CONSTRAINTS := constraints.txt
UPGRADE_VENV ?= .venv-upgrade
# upgrade-check keeps the pinned torch (a newer one may be a CUDA build); TORCH=x.y.z tries another
TORCH ?= $(shell sed -n 's/^torch==//p' $(CONSTRAINTS))

.PHONY: run test install upgrade-check clean

$(VENV)/.installed: setup.py $(CONSTRAINTS)
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet torch -c $(CONSTRAINTS)
	$(PY) -m pip install --quiet -e '.[test]' -c $(CONSTRAINTS)
	touch $@

install: $(VENV)/.installed

run: $(VENV)/.installed
	$(VENV)/bin/quattro launch cartpole --json

test: $(VENV)/.installed
	$(PY) -m pytest -q $(PYTEST_ARGS) test

upgrade-check:
	rm -rf $(UPGRADE_VENV)
	python3 -m venv $(UPGRADE_VENV)
	$(UPGRADE_VENV)/bin/python -m pip install --quiet --upgrade pip
	$(UPGRADE_VENV)/bin/python -m pip install --quiet torch==$(TORCH)
	$(UPGRADE_VENV)/bin/python -m pip install --quiet -e '.[test]'
	$(UPGRADE_VENV)/bin/python -m pytest -q $(PYTEST_ARGS) test
	{ sed -n '/^#/p' $(CONSTRAINTS); \
	  $(UPGRADE_VENV)/bin/python -m pip freeze --exclude-editable | sed 's/+[a-z0-9.]*$$//'; } > $(CONSTRAINTS).new
	mv $(CONSTRAINTS).new $(CONSTRAINTS)
	-git --no-pager diff -- $(CONSTRAINTS)

clean:
	rm -rf $(VENV) $(UPGRADE_VENV) build *.egg-info
