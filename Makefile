# rev2dike: the two commands.
#   make demo   set up .venv (first time: a few minutes) and run the demo analysis
#   make test   set up .venv and run the tests that fit CI
# Other targets: make setup, make validate (the CI subset of the validations, ~14 min), make validate-full
# (every CI-size validation, ~1 h on 2 cores), make docs-cli, make clean.

SHELL := /bin/bash
VENV  := .venv
PY    := $(VENV)/bin/python
export REV2DIKE_PROGRESS ?= 1

.PHONY: setup demo test validate validate-full docs-cli clean

setup:
	@bash scripts/setup-venv.sh

demo: setup
	@bash scripts/demo.sh

test: setup
	$(PY) -m pytest -q --durations=15 tests

validate: setup
	$(VENV)/bin/rev2dike validate --all --size ci --json results/validate/all.json

validate-full: setup
	$(VENV)/bin/rev2dike validate --all --full --size ci --json results/validate/full.json

docs-cli: setup
	$(PY) scripts/gen_cli_docs.py > docs/cli.md

clean:
	rm -rf results .pytest_cache
	rm -f .venv
