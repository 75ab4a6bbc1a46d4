# Design-space sweep (paper §4.2, Table 1): the grid of (S, n, w) split into sweep.shards jobs,
# gathered into one table, filtered, and scored to pick a design (docs/selection.md).  With
# design.select: auto the design stage reads the winner from selected.json.  Rules declare only
# mem_mb, runtime (minutes) and threads, so the same file runs locally and under
# `--workflow-profile profiles/slurm`.  Inputs, outputs and arguments: the stage graph
# (stagegraph/): the shards get the sweep section and the design's tolerances; the gather also the
# fabrication keys the hinge model reads and the design's fit keys, so changing those re-selects
# without rerunning the shards.


rule sweep_shard:
    input:
        unpack(stage_inputs("sweep_shard")),
    output:
        **stage_outputs("sweep_shard"),
    params:
        args=stage_args("sweep_shard"),
    benchmark:
        benchmark_tsv("sweep_shard_{shard}")
    log:
        stage_log("sweep_shard"),
    threads: 1
    resources:
        mem_mb=1024,
        runtime=sweep_shard_runtime_min,
    # one BLAS thread: sweep-shard limits it itself (threadpoolctl, design.sweep.limit_blas_threads)
    shell:
        "orthosis --log {log} {params.args}"


rule sweep_gather:
    input:
        unpack(stage_inputs("sweep_gather")),
    output:
        **stage_outputs("sweep_gather"),
    params:
        args=stage_args("sweep_gather"),
    benchmark:
        benchmark_tsv("sweep_gather")
    log:
        stage_log("sweep_gather"),
    # the realised checks of the best-scored candidates run ahead on the cores the shards left
    threads: 2
    resources:
        mem_mb=3072,
        runtime=30,
    shell:
        "orthosis --log {log} {params.args} --workers {threads}"


# The sweep's figures, a job beside the design stage (which needs only selected.json).
rule sweep_figures:
    input:
        unpack(stage_inputs("sweep_figures")),
    output:
        **stage_outputs("sweep_figures"),
    params:
        args=stage_args("sweep_figures"),
    log:
        stage_log("sweep_figures"),
    threads: 1
    resources:
        mem_mb=1024,
        runtime=10,
    shell:
        "orthosis --log {log} {params.args}"
