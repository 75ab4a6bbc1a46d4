# Phase 2 (§3.2-3.3): optimise the Yoshimura crease pattern around the cut
# ellipses S (Eq. 6-10), develop it flat with the overlap column, assign creases
# and write design.json, the folded mesh, a 1:1 SVG and the FOLD file.
# With design.select: auto the cuts, n and w come from the sweep's winner
# (selected.json, written by rules/sweep.smk).  `params.options` carries the
# whole design section, so changing any design.* value reruns this rule.
# Captions are resolved relative to this file, hence ../report/.

DESIGN_DIR = f"results/{CASE}/design"
# ellipses.json and the reconstruction's whole cloud, whose arm body (the points near the
# ellipse stack) the orthosis is fitted to (design.clearance_mm, design.max_protrusion_mm,
# docs/fit.md: the crop's thumb plane also cuts palm skin the shell must clear), plus the
# sweep's selected.json when the design is chosen automatically
DESIGN_INPUTS = {"ellipses": f"results/{CASE}/ellipses.json", "cloud": f"results/{CASE}/reconstruction/points.ply"}
if config["design"]["select"] == "auto":
    DESIGN_INPUTS["selected"] = f"results/{CASE}/sweep/selected.json"


rule design:
    input:
        **DESIGN_INPUTS,
    output:
        design=f"{DESIGN_DIR}/design.json",
        folded=f"{DESIGN_DIR}/folded.ply",
        svg=f"{DESIGN_DIR}/crease_pattern.svg",
        fold=f"{DESIGN_DIR}/crease_pattern.fold",
        figure=report(
            f"{DESIGN_DIR}/design.png",
            caption="../report/design_pattern.rst",
            category="Design",
        ),
    params:
        options=json.dumps(config["design"], sort_keys=True),
        out_dir=lambda wildcards, output: os.path.dirname(output.design),
        selected=lambda wildcards, input: f"--selected {input.selected}" if "selected" in input.keys() else "",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    benchmark:
        benchmark_tsv("design")
    log:
        f"logs/{CASE}/design.log",
    shell:
        "orthosis --log {log} design --ellipses {input.ellipses:q} --out-dir {params.out_dir:q} "
        "--cloud {input.cloud:q} --options {params.options:q} {params.selected}"

