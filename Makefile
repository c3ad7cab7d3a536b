# softik: the pipeline's one interface. `make` lists the targets.
# Stage targets are real files, so an up-to-date `make all` does nothing.

.DEFAULT_GOAL := help
# Every stage writes its outputs atomically (a failed or interrupted run leaves the previous
# complete ones in place), so make must never delete them: no .DELETE_ON_ERROR, and every
# stage output is precious (not deleted on Ctrl-C either).
SHELL := /bin/bash

PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
SOFTIK := $(VENV)/bin/softik
STAMP := $(VENV)/.installed
RAW := data/raw/default.mcap
THREE := params-three.toml
THREE_RAW := data/raw/three.mcap

OUTPUTS := $(RAW) data/shapes/default.parquet models/default.model.npz reports/default/report.md \
	models/selected.json models/ik_bundle.npz reports/default/closed_loop.md data/shapes/finger.parquet \
	models/finger.model.npz reports/finger/report.md models/finger.selected.json models/finger_bundle.npz \
	$(THREE_RAW) data/shapes/three.parquet models/three.model.npz reports/three/report.md \
	models/three.selected.json models/three_bundle.npz reports/three/closed_loop.md
.PRECIOUS: $(OUTPUTS)

.PHONY: help all test bench lint clean clean-venv finger three validate

include firmware/avr.mk
include firmware/boards.mk

help: ## Show this list of targets
	@grep -hE '^[a-zA-Z_./-]+:.*## ' $(MAKEFILE_LIST) | sed -E 's/:.*## /\t/' | awk -F'\t' '{printf "  \033[36m%-14s\033[0m %s\n", $$1, $$2}'

$(STAMP): pyproject.toml ## Create .venv and install softik with its dev extras
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $@

all: $(STAMP) $(RAW) data/shapes/default.parquet models/default.model.npz models/ik_bundle.npz reports/default/closed_loop.md reports/default/reality_gap.json ## Bootstrap .venv and run the whole pipeline on the virtual rig, ending in the IK bundle, its closed-loop report and the reality-gap sweep

# record does nothing when the recording is up to date for its tables; touch keeps make quiet.
# A finished recording of other [record] parameters is refused (raw data is immutable).
$(RAW): params.toml $(STAMP) ## Record the default plan on the virtual rig
	$(SOFTIK) record --out $@
	@touch $@

data/shapes/default.parquet: $(RAW) params.toml $(STAMP) ## Extract shape vectors from the default recording
	$(SOFTIK) extract $< --out $@ --quiet

models/ik_bundle.npz: models/selected.json params.toml $(STAMP) ## Export the model validate selected as the IK bundle
	$(SOFTIK) export --model models/selected.json --out $@
	@touch $@

models/finger_bundle.npz: models/finger.selected.json params.toml $(STAMP) ## Export the model validate selected on the finger data
	$(SOFTIK) export --model models/finger.selected.json --out $@
	@touch $@

# `make finger` (import, fit, validate the shared real data) ends in the finger data's bundle.
finger: models/finger_bundle.npz

reports/default/closed_loop.md: models/ik_bundle.npz params.toml $(STAMP) ## Closed-loop evaluation of the bundle on the virtual rig
	$(SOFTIK) evaluate $< --out $(@D) --quiet
	@touch $@

# Each [evaluate.gap] scale records, extracts, fits, exports and evaluates its own instance
# (data/raw/gap/, data/shapes/gap/, models/gap/, reports/default/gap/); every stage of it keeps
# its own up-to-date check.
reports/default/reality_gap.json: params.toml $(STAMP) ## Reality gap: bundle against model-based IK over instance spreads (reality_gap.{json,png})
	$(SOFTIK) gap --out $(@D) --quiet
	@touch $@

# fit / validate: local models and their cross-validation. `softik fit` and `softik validate`
# do nothing when their inputs are unchanged; touch keeps make quiet then.
SHAPES := data/shapes/default.parquet
FINGER_DIR := data/external/learning-cube-finger
FIT_ARGS ?= --order 1 --partition tree --regions 46

models/default.model.npz: $(SHAPES) params.toml $(STAMP) ## Fit first-order local models to the default shape table
	$(SOFTIK) fit $< $(FIT_ARGS) --out $@
	@touch $@

reports/default/report.md models/selected.json &: $(SHAPES) params.toml $(STAMP)
	$(SOFTIK) validate $< --out reports/default --selected models/selected.json --quiet
	@touch reports/default/report.md models/selected.json

validate: reports/default/report.md ## Cross-validate the default table (reports/default/, models/selected.json)

data/shapes/finger.parquet: $(FINGER_DIR)/alpha.csv $(FINGER_DIR)/shapes.csv $(STAMP) ## Import the real finger data vendored in data/external/
	$(SOFTIK) import-csv --alpha $(FINGER_DIR)/alpha.csv --shapes $(FINGER_DIR)/shapes.csv --out $@
	@touch $@

models/finger.model.npz: data/shapes/finger.parquet params.toml $(STAMP) ## Fit first-order local models to the finger data
	$(SOFTIK) fit $< $(FIT_ARGS) --out $@
	@touch $@

reports/finger/report.md models/finger.selected.json &: data/shapes/finger.parquet params.toml $(STAMP)
	$(SOFTIK) validate $< --out reports/finger --selected models/finger.selected.json --quiet
	@touch reports/finger/report.md models/finger.selected.json

finger: models/finger.model.npz reports/finger/report.md ## Real finger data: import-csv, fit, validate (reports/finger/)

# The three-tendon finger (params-three.toml, docs/rig.md): the whole chain on its own params
# file and its own outputs, beside the default pipeline's.
$(THREE_RAW): $(THREE) $(STAMP) ## Record the three-tendon finger's plan (params-three.toml)
	$(SOFTIK) --params $(THREE) record --out $@ --quiet
	@touch $@

data/shapes/three.parquet: $(THREE_RAW) $(THREE) $(STAMP) ## Extract shape vectors from the three-tendon recording
	$(SOFTIK) --params $(THREE) extract $< --out $@ --quiet
	@touch $@

models/three.model.npz: data/shapes/three.parquet $(THREE) $(STAMP) ## Fit first-order local models to the three-tendon table
	$(SOFTIK) --params $(THREE) fit $< $(FIT_ARGS) --out $@
	@touch $@

reports/three/report.md models/three.selected.json &: data/shapes/three.parquet $(THREE) $(STAMP)
	$(SOFTIK) --params $(THREE) validate $< --out reports/three --selected models/three.selected.json --quiet
	@touch reports/three/report.md models/three.selected.json

models/three_bundle.npz: models/three.selected.json $(THREE) $(STAMP) ## Export the model validate selected on the three-tendon table
	$(SOFTIK) --params $(THREE) export --model models/three.selected.json --out $@
	@touch $@

reports/three/closed_loop.md: models/three_bundle.npz $(THREE) $(STAMP) ## Closed-loop evaluation of the three-tendon bundle
	$(SOFTIK) --params $(THREE) evaluate $< --out $(@D) --quiet
	@touch $@

three: models/three.model.npz reports/three/report.md reports/three/closed_loop.md ## Three-tendon finger: record, extract, fit, validate, export, evaluate (params-three.toml)

# The firmware simulation tests need the AVR toolchain: built here first (installed with apt-get
# when root); without it they skip, naming the install command.
test: $(STAMP) ## Run the test suite (what CI runs)
	@$(MAKE) --no-print-directory firmware firmware-sim || echo "note: tests/test_firmware_sim.py will skip (make avr-toolchain, as root, installs what it needs)"
	$(PY) -m pytest -q

bench: $(STAMP) ## Run the benchmarks (benchmarks/bench_*.py) and print their figures
	@set -e; for b in benchmarks/bench_*.py; do echo "== $$b"; $(PY) $$b; done

lint: $(STAMP) ## Check style with ruff
	$(PY) -m ruff check pipeline tests benchmarks
	$(PY) -m ruff format --check pipeline tests benchmarks

clean: ## Remove generated data, models and reports (keeps .venv and data/external/)
	find data -mindepth 1 -maxdepth 1 ! -name README.md ! -name external -exec rm -rf {} +
	find models -mindepth 1 ! -name README.md -exec rm -rf {} +
	rm -rf reports .pytest_cache

clean-venv: ## Remove .venv too
	rm -rf $(VENV)
