# Report figures the stages do not draw themselves: a render of the reconstructed cloud, the
# ellipse residuals, the folded design on the arm and its crease pattern, tables of each stage's
# metrics, the top designs of the sweep and the print ticket.  All come from `orthosis figure ...`
# (report/) and only read stage outputs.  They go into `snakemake --report` (make report) under
# the categories Reconstruction, Ellipses, Design, Design space and Fabrication, next to the
# stages' own figures.  Inputs, outputs and arguments: the stage graph (stagegraph/).


rule report_reconstruction:
    input:
        unpack(stage_inputs("report_reconstruction")),
    output:
        **stage_outputs("report_reconstruction"),
    params:
        args=stage_args("report_reconstruction"),
    threads: 1
    resources:
        mem_mb=3000,
        runtime=10,
    log:
        stage_log("report_reconstruction"),
    shell:
        "orthosis --log {log} {params.args}"


rule report_ellipses:
    input:
        unpack(stage_inputs("report_ellipses")),
    output:
        **stage_outputs("report_ellipses"),
    params:
        args=stage_args("report_ellipses"),
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    log:
        stage_log("report_ellipses"),
    shell:
        "orthosis --log {log} {params.args}"


rule report_design:
    input:
        unpack(stage_inputs("report_design")),
    output:
        **stage_outputs("report_design"),
    params:
        args=stage_args("report_design"),
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    log:
        stage_log("report_design"),
    shell:
        "orthosis --log {log} {params.args}"


rule report_sweep:
    input:
        unpack(stage_inputs("report_sweep")),
    output:
        **stage_outputs("report_sweep"),
    params:
        args=stage_args("report_sweep"),
    threads: 1
    resources:
        mem_mb=500,
        runtime=5,
    log:
        stage_log("report_sweep"),
    shell:
        "orthosis --log {log} {params.args}"


rule report_fabrication:
    input:
        unpack(stage_inputs("report_fabrication")),
    output:
        **stage_outputs("report_fabrication"),
    params:
        args=stage_args("report_fabrication"),
    threads: 1
    resources:
        mem_mb=500,
        runtime=5,
    log:
        stage_log("report_fabrication"),
    shell:
        "orthosis --log {log} {params.args}"
