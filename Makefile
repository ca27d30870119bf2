# Two commands set everything up on a fresh machine:
#   make demo   a simulated lab session end to end on the twins (no hardware)
#   make test   the test suite (what CI runs)
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

.PHONY: install demo test bench lint
install: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/rig demo --out demo-output --force   # replaces the last demo's output

test: $(STAMP)
	$(PY) -m pytest -q

bench: $(STAMP)
	$(PY) -m benchmarks

lint: $(STAMP)
	$(VENV)/bin/ruff check .
