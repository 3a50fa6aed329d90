# Each target creates .venv and installs what it needs (the CPU torch wheel first, so that no
# dependency pulls a CUDA build), then runs.  install ends by compiling the env core into numba's
# cache (python -m sc_gym.warmup: about a minute once), so that the first env a user makes starts at once.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: install demo test bench paper evaluate docs clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e ".[rl,dev,oracle,docs]"
	$(PY) -m sc_gym.apps.warmup
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/sc-gym demo

test: $(STAMP)
	$(PY) -m pytest -q -n 2 tests

bench: $(STAMP)
	$(PY) bench/step_speed.py

evaluate: $(STAMP)
	$(VENV)/bin/sc-gym evaluate

paper: $(STAMP)
	$(VENV)/bin/sc-gym paper --out results/paper

# the documentation site (mkdocs.yml, docs/) into site/; --strict: any warning fails the build
docs: $(STAMP)
	$(VENV)/bin/mkdocs build --strict --site-dir site

clean:
	rm -rf $(VENV) build dist site *.egg-info .pytest_cache
