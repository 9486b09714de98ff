# Two commands for a new user (see README "Quick start"):
#   make serve   - install into .venv if needed, then serve the app at http://127.0.0.1:8000
#   make test    - install into .venv if needed, then run the whole test suite (as CI does)
VENV ?= .venv
PYTHON ?= python3
STAMP := $(VENV)/.installed

.PHONY: serve test lint bench clean-venv

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --upgrade pip
	$(VENV)/bin/python -m pip install --quiet -e '.[dev,ros2]'
	touch $(STAMP)

serve: $(STAMP)
	$(VENV)/bin/study-app serve

test: $(STAMP)
	scripts/test.sh

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy study_app analysis

bench: $(STAMP)
	$(VENV)/bin/python benchmarks/bench_controller.py
	$(VENV)/bin/python benchmarks/bench_anova.py

clean-venv:
	rm -rf $(VENV)
