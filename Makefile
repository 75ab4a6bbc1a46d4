# Two commands from a fresh clone: `make run` (whole workflow on the bundled
# synthetic arm) and `make test`.  Both set up the environment first if needed.
SHELL := /bin/bash
VENV := .venv
STAMP := $(VENV)/.setup-stamp
CORES ?= 2
CONFIG ?= configs/config.yaml
SNAKEMAKE := $(VENV)/bin/snakemake

.PHONY: setup run test test-fast report board dataset lint dag slurm-test clean

setup: $(STAMP)

$(STAMP): requirements.lock pyproject.toml scripts/setup.sh
	bash scripts/setup.sh
	touch $@

run: setup
	$(SNAKEMAKE) --cores $(CORES) --configfile $(CONFIG) --printshellcmds

test: setup
	$(VENV)/bin/python -m pytest -q tests

test-fast: setup
	$(VENV)/bin/python -m pytest -q tests -m "not slow"

dataset: setup
	$(VENV)/bin/orthosis synthetic-arm --out data/synthetic_arm --config configs/config.yaml

lint: setup
	$(SNAKEMAKE) --lint --configfile $(CONFIG)

dag: setup
	$(SNAKEMAKE) -n --configfile $(CONFIG)

clean:
	rm -rf results logs .snakemake
