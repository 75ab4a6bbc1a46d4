# Report figures the stages do not draw themselves: a render of the reconstructed
# cloud, the ellipse residuals, the folded design on the arm and its crease pattern,
# tables of each stage's metrics, the top designs of the sweep and the print ticket.
# All come from `orthosis figure ...` (report/*.py) and only read stage
# outputs.  They go into `snakemake --report` (make report) under the categories
# Reconstruction, Ellipses, Design, Design space and Fabrication, next to the
# stages' own figures.  CASE, json and config come from the Snakefile.
# Captions resolve relative to this file, hence ../report/.

REPORT_FIG = f"results/{CASE}/figures"


rule report_reconstruction:
    input:
        report=f"results/{CASE}/reconstruction/report.json",
        points=f"results/{CASE}/reconstruction/points.ply",
    output:
        cloud=report(
            f"{REPORT_FIG}/reconstruction_cloud.png",
            caption="../report/report_reconstruction_cloud.rst",
            category="Reconstruction",
        ),
        metrics=report(
            f"{REPORT_FIG}/reconstruction_metrics.html",
            caption="../report/report_reconstruction_metrics.rst",
            category="Reconstruction",
        ),
    threads: 1
    resources:
        mem_mb=3000,
        runtime=10,
    log:
        f"logs/{CASE}/report_reconstruction.log",
    shell:
        "orthosis --log {log} figure reconstruction --report {input.report:q} --points {input.points:q} "
        "--cloud-png {output.cloud:q} --metrics-html {output.metrics:q}"


rule report_ellipses:
    input:
        ellipses=f"results/{CASE}/ellipses.json",
    output:
        residuals=report(
            f"{REPORT_FIG}/ellipses_residuals.png",
            caption="../report/report_ellipses_residuals.rst",
            category="Ellipses",
        ),
        metrics=report(
            f"{REPORT_FIG}/ellipses_metrics.html",
            caption="../report/report_ellipses_metrics.rst",
            category="Ellipses",
        ),
        # the scale (board or scan unit) and the arm's circumferences: included at the top of
        # the report's first page by report/workflow.rst
        size_check=f"{REPORT_FIG}/size_check.rst",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    log:
        f"logs/{CASE}/report_ellipses.log",
    shell:
        "orthosis --log {log} figure ellipses --ellipses {input.ellipses:q} "
        "--residuals-png {output.residuals:q} --metrics-html {output.metrics:q} "
        "--size-check-rst {output.size_check:q}"


rule report_design:
    input:
        design=f"results/{CASE}/design/design.json",
        folded=f"results/{CASE}/design/folded.ply",
        fold=f"results/{CASE}/design/crease_pattern.fold",
        cloud=f"results/{CASE}/cropped.ply",
        ellipses=f"results/{CASE}/ellipses.json",
        points=f"results/{CASE}/reconstruction/points.ply",
    output:
        fit_map=report(
            f"{REPORT_FIG}/design_fit_map.png",
            caption="../report/report_design_fit_map.rst",
            category="Design",
        ),
        on_arm=report(
            f"{REPORT_FIG}/design_on_arm.png",
            caption="../report/report_design_on_arm.rst",
            category="Design",
        ),
        crease=report(
            f"{REPORT_FIG}/design_crease_pattern.png",
            caption="../report/report_design_crease_pattern.rst",
            category="Design",
        ),
        metrics=report(
            f"{REPORT_FIG}/design_metrics.html",
            caption="../report/report_design_metrics.rst",
            category="Design",
        ),
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    log:
        f"logs/{CASE}/report_design.log",
    shell:
        "orthosis --log {log} figure design --design {input.design:q} --folded {input.folded:q} "
        "--fold {input.fold:q} --cloud {input.cloud:q} --on-arm-png {output.on_arm:q} "
        "--crease-png {output.crease:q} --metrics-html {output.metrics:q} "
        "--ellipses {input.ellipses:q} --fit-cloud {input.points:q} --fit-png {output.fit_map:q}"


rule report_sweep:
    input:
        selected=f"results/{CASE}/sweep/selected.json",
    output:
        table=report(
            f"{REPORT_FIG}/sweep_top_designs.html",
            caption="../report/report_sweep_table.rst",
            category="Design space",
        ),
    params:
        top=10,
    threads: 1
    resources:
        mem_mb=500,
        runtime=5,
    log:
        f"logs/{CASE}/report_sweep.log",
    shell:
        "orthosis --log {log} figure sweep --selected {input.selected:q} --table-html {output.table:q} "
        "--top {params.top}"


rule report_fabrication:
    input:
        ticket=f"results/{CASE}/fabrication/ticket.json",
        ticket_md=f"results/{CASE}/fabrication/ticket.md",
    output:
        ticket=report(
            f"{REPORT_FIG}/fabrication_ticket.html",
            caption="../report/report_fabrication_ticket.rst",
            category="Fabrication",
        ),
    threads: 1
    resources:
        mem_mb=500,
        runtime=5,
    log:
        f"logs/{CASE}/report_fabrication.log",
    shell:
        "orthosis --log {log} figure fabrication --ticket {input.ticket:q} --ticket-md {input.ticket_md:q} "
        "--ticket-html {output.ticket:q}"
