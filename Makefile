# Two commands from a fresh clone: `make run` (whole workflow on the bundled
# synthetic arm) and `make test`.  Both set up the environment first if needed.
SHELL := /bin/bash
VENV := .venv
STAMP := $(VENV)/.setup-stamp
CORES ?= 2
CONFIG ?= configs/config.yaml
SNAKEMAKE := $(VENV)/bin/snakemake
# Snakemake reads --configfile before the workflow runs, with its own message (a traceback for a
# missing file); the config check first gives one line naming the file and line instead.
CHECK_CONFIG := $(VENV)/bin/orthosis check-config $(CONFIG) >/dev/null

.PHONY: setup run test test-fast report board dataset lint dag slurm-test studio clean

setup: $(STAMP)

$(STAMP): requirements.lock pyproject.toml scripts/setup.sh
	bash scripts/setup.sh
	touch $@

run: setup
	@$(CHECK_CONFIG)
	$(SNAKEMAKE) --cores $(CORES) --configfile $(CONFIG) --printshellcmds

# Includes the Slurm test (a real one-node cluster on localhost) when run as
# root; ORTHOSIS_SLURM_TEST=0 leaves it out.
test: setup
	ORTHOSIS_SLURM_TEST=$${ORTHOSIS_SLURM_TEST-1} $(VENV)/bin/python -m pytest -q tests

# The sweep through snakemake --executor slurm on a local one-node Slurm (root; a few minutes).
slurm-test: setup
	ORTHOSIS_SLURM_TEST=1 $(VENV)/bin/python -m pytest -q -s -m slurm tests/test_sweep_slurm.py

test-fast: setup
	$(VENV)/bin/python -m pytest -q tests -m "not slow"

dataset: setup
	$(VENV)/bin/orthosis synthetic-arm --out data/synthetic_arm --config configs/config.yaml

# ruff (pyproject.toml [tool.ruff]) on the Python, then Snakemake's linter on the workflow.  Its one
# lint we leave is "specify a conda environment or container": the environment is the pinned .venv.
lint: setup
	$(VENV)/bin/ruff check .
	@out=$$($(SNAKEMAKE) --lint --configfile $(CONFIG) 2>&1 || true); \
	other=$$(printf '%s\n' "$$out" | grep '^    \* ' | grep -v 'Specify a conda environment or container' || true); \
	if [ -n "$$other" ]; then printf '%s\n' "$$out"; echo "snakemake --lint: the lints above"; exit 1; fi; \
	echo "snakemake --lint: no lints (beside the conda/container one)"

dag: setup
	@$(CHECK_CONFIG)
	$(SNAKEMAKE) -n --configfile $(CONFIG)

# The HTML report of each case (self-contained): runs what is missing, then writes results/{case}/report.html
# (one per case of a case sheet, each with that case's files only).
report: setup
	@$(CHECK_CONFIG)
	$(SNAKEMAKE) --cores $(CORES) --configfile $(CONFIG)
	@for case in $$($(VENV)/bin/python -c 'import sys, yaml; from pipeline.cases import workflow_cases; print(" ".join(workflow_cases(yaml.safe_load(open(sys.argv[1])), sys.argv[1])))' $(CONFIG)); do \
	$(SNAKEMAKE) --cores $(CORES) --configfile $(CONFIG) --report results/$$case/report.html \
	  $$($(VENV)/bin/python -c 'import sys, yaml, stagegraph; from pipeline.cases import workflow_cases; c = workflow_cases(yaml.safe_load(open(sys.argv[1])), sys.argv[1])[sys.argv[2]]; print(" ".join(stagegraph.targets(c, sys.argv[2])))' $(CONFIG) $$case) \
	  && echo "report: results/$$case/report.html" || exit 1; done

# The config's ChArUco board as a 1:1 SVG to print (check the 100 mm bar).
board: setup
	$(VENV)/bin/orthosis board --config $(CONFIG) --out board.svg

# The studio (docs/studio.md): the case in the browser at http://127.0.0.1:8080, changed live.
studio: setup
	$(VENV)/bin/orthosis studio --config $(CONFIG) --port $${PORT-8080}

clean:
	rm -rf results logs .snakemake
