# retrospect: closed-loop trajectory prediction with retrospection. `make help` lists the targets.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
PIP    := $(PY) -m pip
TORCH  := torch==2.13.0
ARGS   ?=
PROFILE ?= full
STAMP  := $(VENV)/.installed

.DEFAULT_GOAL := help
.PHONY: help setup train eval data test test-fast tensorboard reproduce-tables benchmark lint clean

help: ## list the targets
	@grep -E '^[a-zA-Z_-]+:.*?## ' $(MAKEFILE_LIST) | awk 'BEGIN {FS = ":.*?## "}; {printf "  %-18s %s\n", $$1, $$2}'

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	# torch first and pinned: an unpinned torch (also asked for by av2) would pull a multi-GB CUDA build
	$(PIP) install -q $(TORCH)
	$(PIP) install -q -e '.[dev,all]'
	touch $(STAMP)

setup: $(STAMP) ## create .venv: torch==2.13.0 first, then the project with its dev and data set extras

train: setup ## train the default experiment (SUMO data is generated on first use); ARGS='head=ret_s ...'
	$(PY) -m retrospect.train $(ARGS)

eval: setup ## evaluate a checkpoint: make eval ARGS='ckpt_path=... eval.agent_dropout=0.1'
	$(PY) -m retrospect.eval $(ARGS)

data: setup ## build (or load) the data cache and print counts: make data ARGS='data=sumo_av plot=rollout.png'
	$(PY) -m retrospect.data $(ARGS)

test: setup ## run the test suite
	$(PY) -m pytest -q -n 2 $(ARGS)

tensorboard: setup ## serve TensorBoard over every run and sweep in outputs/
	$(VENV)/bin/tensorboard --logdir outputs/ --bind_all

reproduce-tables: setup ## every table and figure: PROFILE=quick (target <= 45 min) | full (the README's, hours) | paper (GPU)
	$(PY) -m retrospect.tables profile=$(PROFILE) $(ARGS)

benchmark: setup ## predictor speed and closed-loop/open-loop cost ratio on this machine
	$(PY) benchmarks/predictor_speed.py
	$(PY) benchmarks/closed_loop_cost.py

lint: setup ## ruff
	$(VENV)/bin/ruff check src tests

clean: ## remove the venv, caches and outputs
	rm -rf $(VENV) .cache outputs/* .pytest_cache .ruff_cache src/*.egg-info
	touch outputs/.gitkeep
