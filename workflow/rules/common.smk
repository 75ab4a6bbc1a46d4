# Shared helpers for all rule files.  CASES (case name -> validated config) comes from the
# Snakefile.  Each rule's inputs, outputs and command line come from the stage graph
# (stagegraph/__init__.py), the one place that states them: the studio's exact build runs the
# same commands.  Shell commands call the `orthosis` console script of the interpreter that runs
# Snakemake, so a venv works without activating it.
import os
import re
import sys

import stagegraph

shell.prefix(f'export PATH="{os.path.dirname(sys.executable)}:$PATH"; ')


wildcard_constraints:
    case="|".join(re.escape(c) for c in sorted(CASES, key=len, reverse=True)),
    shard=r"\d+",


def case_config(wildcards):
    return CASES[wildcards.case]


def stage_inputs(stage):
    """A rule's input function: the stage's inputs for the case's config."""
    return lambda wildcards: stagegraph.paths(stagegraph.STAGES[stage].inputs(CASES[wildcards.case]), wildcards.case)


def stage_outputs(stage, case_config=None):
    """A rule's outputs (templates with {case}): report() and directory() as the graph says.

    Every output is flagged update(): Snakemake then neither deletes it before the job runs nor
    after the job fails; it copies it aside and puts the copy back if the job fails.  A stage
    writes each output under a temporary name and renames it into place, so a finished stage's
    outputs stay until its rerun has succeeded (docs/safety.md)."""
    out = {}
    for name, o in stagegraph.STAGES[stage].outputs(case_config or next(iter(CASES.values()))).items():
        path = o.path
        if o.directory:
            path = directory(path)
        path = update(path)
        if o.caption:
            path = report(path, caption=o.caption, category=o.category)
        out[name] = path
    return out


def stage_args(stage):
    """A rule's params function: the stage's shell-quoted arguments, from the graph's own paths.  It
    takes only the wildcards, so Snakemake compares it with the value it stored for the outputs (a
    params function that asks for input, output or threads counts as derived and is not compared):
    a change to a config key the stage reads reruns it, and only it and what depends on it."""

    def args(wildcards):
        case_config, extra = CASES[wildcards.case], {k: v for k, v in wildcards.items() if k != "case"}
        s = stagegraph.STAGES[stage]
        return stagegraph.shell_args(stage, case_config, stagegraph.paths(s.inputs(case_config), wildcards.case, **extra),
                                     stagegraph.paths(s.outputs(case_config), wildcards.case, **extra),
                                     dict(wildcards.items()))

    return args


def stage_log(stage):
    return stagegraph.STAGES[stage].log


def benchmark_tsv(rule):
    """Where Snakemake's `benchmark:` of a rule goes (wall time, memory, I/O per run; a log, not an artefact)."""
    return f"logs/{{case}}/benchmarks/{rule}.tsv"


def sweep_shard_runtime_min(wildcards):
    """Runtime request per shard: 0.5 s a design (several times what one core of this workstation
    needs), so a cluster job is not killed at its limit.  Override per site with
    --set-resources sweep_shard:runtime=..."""
    sweep = CASES[wildcards.case]["sweep"]
    return 10 + int((sweep["limit"] or 36876) / int(sweep["shards"]) * 0.5 / 60)
