# The workflow lives in workflow/ (the Snakemake workflow catalog's layout: Snakefile, rules/*.smk,
# schemas/, report/); the configuration in configs/.  This file lets `snakemake` run from the
# repository root as it always has.  (The include: directive keeps the including file's default
# target, which is none here, so the workflow's own `rule all` is taken over explicitly.)
workflow.include("workflow/Snakefile", overwrite_default_target=True)
