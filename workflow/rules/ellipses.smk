# Phase 1 (§3.1): slice the cropped cloud every ellipses.step_mm and fit the
# ellipse set E (Eq. 1-4).  `params.options` carries the whole config section,
# so changing any ellipses.* value reruns this rule.  `params.scale_source` says
# what sets the cloud's scale (the board, or the scan's unit): the stage records
# it next to the arm's measured circumferences and stops when these are outside
# human ranges (ellipses.size_check).  Captions are resolved relative to this
# file, hence ../report/.  scale_source_json comes from common.smk.


ELLIPSES_INPUTS = {"cloud": f"results/{CASE}/cropped.ply"}
if RANGE_AUTO:                       # from_mm / to_mm auto: the range of landmarks.json
    ELLIPSES_INPUTS["landmarks"] = LANDMARKS_JSON


rule ellipses:
    input:
        **ELLIPSES_INPUTS,
    output:
        ellipses=f"results/{CASE}/ellipses.json",
        figure=report(
            f"results/{CASE}/figures/ellipses_cuts.png",
            caption="../report/ellipses_cuts.rst",
            category="Ellipses",
        ),
        stack=report(
            f"results/{CASE}/figures/ellipses_stack.png",
            caption="../report/ellipses_stack.rst",
            category="Ellipses",
        ),
    params:
        options=section_json("ellipses"),
        scale_source=scale_source_json(),
        figures_dir=lambda wildcards, output: os.path.dirname(output.figure),
        landmarks=landmarks_arg,
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
    benchmark:
        benchmark_tsv("ellipses")
    log:
        f"logs/{CASE}/ellipses.log",
    shell:
        "orthosis --log {log} ellipses --cloud {input.cloud:q} --out {output.ellipses:q} "
        "--figures-dir {params.figures_dir:q} --options {params.options:q} "
        "--scale-source {params.scale_source:q} {params.landmarks}"

