# Two commands for a new user (see README "Quick start"):
#   make serve   - install into .venv if needed, then serve the app at http://127.0.0.1:8000
#   make test    - install into .venv if needed, then run the whole test suite (as CI does)
VENV ?= .venv
PYTHON ?= python3
STAMP := $(VENV)/.installed

.PHONY: serve test lint bench audit lock clean-venv

# The locked versions (requirements.lock, with hashes; scripts/lock.sh regenerates it), then the
# project itself without resolving again; pip check fails if the lock misses a requirement.
$(STAMP): pyproject.toml requirements.lock
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --upgrade pip
	$(VENV)/bin/python -m pip install --quiet --require-hashes -r requirements.lock
	$(VENV)/bin/python -m pip install --quiet --no-deps -e .
	$(VENV)/bin/python -m pip check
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

audit: $(STAMP)
	$(VENV)/bin/python scripts/audit_lock.py

lock:
	scripts/lock.sh

clean-venv:
	rm -rf $(VENV)
