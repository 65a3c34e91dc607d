# Everyday targets; the README's two commands are the canonical ones.
VENV ?= .venv
PY := $(VENV)/bin/python

.PHONY: install test test-slow bench clean

$(VENV)/bin/loiter:
	python3 -m venv $(VENV) && $(VENV)/bin/pip install -q -e ".[dev]"

install: $(VENV)/bin/loiter

test: install
	$(PY) -m pytest -n 2 -q

test-slow: install
	$(PY) -m pytest -n 2 -q -m slow

bench: install
	$(PY) benchmarks/batch.py

clean:
	rm -rf $(VENV) loiter-out .pytest_cache
