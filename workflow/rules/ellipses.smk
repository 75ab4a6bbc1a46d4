# Phase 1 (§3.1): slice the cropped cloud every ellipses.step_mm and fit the ellipse set E
# (Eq. 1-4).  The arguments carry the whole ellipses section (any change reruns the rule) and
# what sets the cloud's scale (the board, or the scan's unit) for the size check.  Inputs,
# outputs and arguments: the stage graph (stagegraph/).


rule ellipses:
    input:
        unpack(stage_inputs("ellipses")),
    output:
        **stage_outputs("ellipses"),
    params:
        args=stage_args("ellipses"),
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
    benchmark:
        benchmark_tsv("ellipses")
    log:
        stage_log("ellipses"),
    shell:
        "orthosis --log {log} {params.args}"
