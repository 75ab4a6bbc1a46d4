# Phase 2 (§3.2-3.3): optimise the Yoshimura crease pattern around the cut ellipses S (Eq. 6-10),
# develop it flat with the overlap column, assign creases and write design.json, the folded mesh,
# a 1:1 SVG and the FOLD file.  With design.select: auto the cuts, n and w come from the sweep's
# winner (selected.json).  The arguments carry the whole design section, so changing any design.*
# value reruns this rule.  Inputs, outputs and arguments: the stage graph (stagegraph/).


rule design:
    input:
        unpack(stage_inputs("design")),
    output:
        **stage_outputs("design"),
    params:
        args=stage_args("design"),
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    benchmark:
        benchmark_tsv("design")
    log:
        stage_log("design"),
    shell:
        "orthosis --log {log} {params.args}"
