# Phase 1 (§3.1) input: photos (or a scan) -> metric, board-aligned cloud -> landmarks (base,
# wrist, thumb, fingers: the automatic crop and ellipse range, landmarks.json) -> cleaned, cropped
# arm.  The landmarks run for a case whose crop or ellipse-range key is auto (the default); the
# stages then read landmarks.json for those keys.  Inputs, outputs and arguments: the stage graph
# (stagegraph/), through common.smk's helpers.


rule reconstruct:
    input:
        unpack(stage_inputs("reconstruct")),
    output:
        **stage_outputs("reconstruct"),
    params:
        args=stage_args("reconstruct"),
        # the photos or scan by content (not by the folder's mtime): a changed photo reruns the stage
        source_sha256=lambda wildcards: stagegraph.source_digest(CASES[wildcards.case]),
    threads: workflow.cores
    resources:
        mem_mb=8000,
        runtime=30,
    benchmark:
        benchmark_tsv("reconstruct")
    log:
        stage_log("reconstruct"),
    shell:
        "orthosis --log {log} {params.args} --threads {threads}"


rule landmarks:
    input:
        unpack(stage_inputs("landmarks")),
    output:
        **stage_outputs("landmarks"),
    params:
        args=stage_args("landmarks"),
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
    benchmark:
        benchmark_tsv("landmarks")
    log:
        stage_log("landmarks"),
    shell:
        "orthosis --log {log} {params.args}"


rule crop:
    input:
        unpack(stage_inputs("crop")),
    output:
        **stage_outputs("crop"),
    params:
        args=stage_args("crop"),
    threads: 1
    resources:
        mem_mb=4000,
        runtime=10,
    benchmark:
        benchmark_tsv("crop")
    log:
        stage_log("crop"),
    shell:
        "orthosis --log {log} {params.args}"
