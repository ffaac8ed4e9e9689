# gfpas — `make help` lists the targets. Every target that needs the venv creates it first.
SHELL := /bin/bash
VENV ?= .venv
PY := $(VENV)/bin/python
# The CPU wheel that lies on these machines' disk; an unpinned torch pulls a CUDA build of GBs.
TORCH_VERSION := 2.13.0
PRESET ?= quick
NETWORKS ?= searched
# Seeds of the comparison of search strategies; empty: the preset's (smoke 2, quick 3, paper 3).
SEARCH_SEEDS ?=
export SDL_VIDEODRIVER ?= offscreen

.DEFAULT_GOAL := help
.PHONY: help install reproduce-tables run test test-slow test-all lint format ui tracking-server bench metrics-doc clean

help: ## Show this list of targets
	@grep -E '^[a-zA-Z_-]+:.*?## ' $(MAKEFILE_LIST) | \
		awk 'BEGIN {FS = ":.*?## "}; {printf "  \033[36m%-12s\033[0m %s\n", $$1, $$2}'

# hydra/launcher=ray_cluster's plugin (the `cluster` extra's pin in pyproject.toml), installed
# beside the venv's packages, not among them: every composition of a process that sees it pays
# for its AWS config, so only the processes that put it on PYTHONPATH do (make test's sweep).
# --no-deps: the venv has what its local launcher imports (ray); the plugin's cloudpickle<3
# and boto3 are for its AWS launcher.
RAY_LAUNCHER_VERSION := 1.2.2
RAY_LAUNCHER_DIR := $(VENV)/plugins/hydra-ray-launcher

$(VENV)/.installed: pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet torch==$(TORCH_VERSION)
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $@

$(RAY_LAUNCHER_DIR)/.installed-$(RAY_LAUNCHER_VERSION): | $(VENV)/.installed
	rm -rf $(RAY_LAUNCHER_DIR)
	$(PY) -m pip install --quiet --no-deps --target $(RAY_LAUNCHER_DIR) \
		hydra-ray-launcher==$(RAY_LAUNCHER_VERSION)
	touch $@

install: $(VENV)/.installed $(RAY_LAUNCHER_DIR)/.installed-$(RAY_LAUNCHER_VERSION) ## Create .venv with torch (CPU) and gfpas + dev tools

reproduce-tables: install ## The paper's study end to end + report in docs/report/$(PRESET) (PRESET=smoke|quick|standard|paper, NETWORKS=searched|shipped, SEARCH_SEEDS=N)
	$(PY) -m gfpas.pipeline --preset $(PRESET) --networks $(NETWORKS) \
		$(if $(SEARCH_SEEDS),--search-seeds $(SEARCH_SEEDS))

run: reproduce-tables ## Alias of reproduce-tables

test: install ## Fast tests (what CI runs); skips tests marked slow
	$(PY) -m pytest

test-slow: install ## Only the slow end-to-end tests
	$(PY) -m pytest -m slow

test-all: install ## Every test
	$(PY) -m pytest -m ''

lint: install ## ruff check and format check
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

format: install ## Apply ruff's fixes and format
	$(VENV)/bin/ruff check --fix .
	$(VENV)/bin/ruff format .

ui: install ## MLflow UI over the project's store, on http://127.0.0.1:5000
	@echo "Runs tables: http://127.0.0.1:5000/#/experiments?workflowType=machine_learning" \
		"(or pick 'Model training' at the top left once; the browser keeps it)"
	$(VENV)/bin/mlflow ui --backend-store-uri sqlite:///$(CURDIR)/mlflow.db \
		--default-artifact-root $(CURDIR)/mlartifacts --host 127.0.0.1 --port 5000

tracking-server: install ## PostgreSQL + MLflow server on 127.0.0.1:5001 for sweeps over many processes or machines
	$(PY) -m gfpas.tracking.server

bench: install ## Benchmarks, each printing ratios measured side by side in one run
	$(PY) benchmarks/es_engine.py
	$(PY) benchmarks/es_backends.py
	$(PY) benchmarks/driving_env.py
	$(PY) benchmarks/bc_training.py
	$(PY) benchmarks/adapt_rollouts.py
	$(PY) benchmarks/adapt_throughput.py
	$(PY) benchmarks/search_strategies.py
	$(PY) benchmarks/start_up.py

metrics-doc: install ## Regenerate docs/metrics.md from gfpas.tracking.metrics
	$(PY) -m gfpas.tracking.metrics > docs/metrics.md

clean: ## Remove run outputs (keeps mlflow.db and mlartifacts/)
	rm -rf outputs multirun/*/ state data
