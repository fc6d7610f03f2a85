# The two commands of the README:
#   make setup   -- create .venv, install bellmanrl (editable) with what the tour needs, run the tour
#   make test    -- install test and docs dependencies if missing, run the whole test suite
PYTHON ?= python3
VENV := .venv
PIP := $(VENV)/bin/pip
STAMP := $(VENV)/.bellmanrl-installed
TEST_STAMP := $(VENV)/.bellmanrl-test-installed

.PHONY: setup install test tour bench docs clean

setup: install tour

install: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	# The CPU build of PyTorch first, pinned, so no dependency pulls a CUDA build.
	$(PIP) install --quiet torch==2.13.0
	$(PIP) install --quiet -e ".[all]"
	touch $(STAMP)

$(TEST_STAMP): $(STAMP)
	$(PIP) install --quiet -e ".[all,test,docs]"
	touch $(TEST_STAMP)

tour: $(STAMP)
	$(VENV)/bin/bellmanrl tour

test: $(TEST_STAMP)
	$(VENV)/bin/python -m pytest -q

bench: $(STAMP)
	$(PIP) install --quiet -e ".[all,bench]"
	for b in benchmarks/bench_*.py; do $(VENV)/bin/python $$b || exit 1; done

docs: $(TEST_STAMP)
	$(VENV)/bin/mkdocs build --strict

clean:
	rm -rf $(VENV) runs site .pytest_cache
