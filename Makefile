# flockenv developer commands. `make help` lists them.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
HASH   := $(shell cksum pyproject.toml | cut -d' ' -f1)
STAMP  := $(VENV)/.installed-dev-$(HASH)
CORE   := $(VENV)/.installed-core-$(HASH)
DOCS   := $(VENV)/.installed-docs-$(HASH)

.DEFAULT_GOAL := help
.PHONY: help setup setup-core demo test test-fast test-physics lint format bench bench-full experiment docs clean

help:  ## list the targets
	@grep -E '^[a-z-]+:.*##' $(MAKEFILE_LIST) | awk -F':.*## ' '{printf "  make %-13s %s\n", $$1, $$2}'

# Two install levels: the core (numpy, numba, gymnasium, pettingzoo, ...) is all the demo
# needs; the dev tools add the test runner, ruff and the train/distributed extras.
$(CORE): pyproject.toml
	@[ -x $(PY) ] || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e .
	@rm -f $(VENV)/.installed-core-*
	@touch $(CORE)

$(STAMP): $(CORE)
	$(PY) -m pip install -q -e ".[dev]"
	@rm -f $(VENV)/.installed-dev-*
	@touch $(STAMP)

$(DOCS): $(CORE)
	$(PY) -m pip install -q -e ".[docs]"
	@rm -f $(VENV)/.installed-docs-*
	@touch $(DOCS)

setup-core: $(CORE)  ## create .venv and install flockenv alone (what the demo needs)

setup: $(STAMP)  ## create .venv and install flockenv with its dev tools

demo: setup-core  ## run the main job: `flockenv simulate` on the embedded default config
	$(PY) -m flockenv simulate

test: setup  ## run the whole test suite (unit + physics validation)
	$(PY) -m pytest

test-fast: setup  ## quick loop: everything except physics/slow runs
	$(PY) -m pytest -m "not physics and not slow"

test-physics: setup  ## only the physics-validation runs
	$(PY) -m pytest -m physics

lint: setup  ## ruff lint + format check
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

format: setup  ## apply ruff fixes and formatting
	$(VENV)/bin/ruff check --fix .
	$(VENV)/bin/ruff format .

experiment: setup  ## does learning find marginal control? PPO + law search + analysis (~1 h)
	$(PY) -m flockenv experiment configs/experiment/default.yaml

# The engine benchmarks time the live code against flockenv at a pinned git revision
# (benchmarks/baseline.py checks it out into a temporary worktree): run from a git
# checkout with its history.
bench: setup  ## benchmarks (a few minutes); figures go in docs/studies/performance/README.md
	$(PY) benchmarks/run_all.py

bench-full: setup  ## benchmarks at the issue's sizes, up to N = 262144 (~15 min)
	$(PY) benchmarks/run_all.py --full

# -W: every warning is an error; -n (nitpicky): so is every unresolved cross-reference;
# MyST warns about broken links between pages. No linkcheck: it needs the network. -E: read
# every page again (a page left unread would keep its warnings quiet).
docs: $(DOCS)  ## build the documentation site (Sphinx + furo + MyST) into docs/_build/html
	$(VENV)/bin/sphinx-build -W --keep-going $(NITPICK) -E -q -b html docs docs/_build/html
	@echo "docs: open docs/_build/html/index.html"

clean:  ## remove the virtualenv and caches
	rm -rf $(VENV) .pytest_cache .ruff_cache runs docs/_build
