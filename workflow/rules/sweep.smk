# Design-space sweep (paper §4.2, Table 1): the grid of (S, n, w) split into
# config sweep.shards jobs, gathered into one table, filtered, and scored to
# pick a design (docs/selection.md).  With design.select: auto the design
# stage reads the winner from selected.json.  Rules declare only mem_mb,
# runtime (minutes) and threads, so the same file runs locally and under
# `--workflow-profile profiles/slurm`.  Captions resolve relative to this file.

SWEEP = config["sweep"]
SWEEP_SHARDS = int(SWEEP["shards"])
SWEEP_DIR = f"results/{CASE}/sweep"
# The sweep section plus the design tolerances (and any optimiser settings of
# the design section), so the sweep optimises exactly as the design stage does.
_SWEEP_DESIGN_KEYS = ("max_evaluations_per_cut", "starts")
SWEEP_OPTIONS = json.dumps(
    {
        **SWEEP,
        "tol_length_mm": config["design"]["tol_length_mm"],
        "tol_developability_deg": config["design"]["tol_developability_deg"],
        "design": {k: config["design"][k] for k in _SWEEP_DESIGN_KEYS},
    },
    sort_keys=True,
    separators=(",", ":"),
)
# The gather also gets the fabrication keys the hinge model reads (crease width and margin,
# the printability filter; docs/selection.md): changing them reruns the gather, not the shards.
# So does the design section's fit (design.clearance_mm, design.max_protrusion_mm; docs/fit.md):
# the fit filter and the realised check are the gather's.
from design.sweep_grid import fit_options as _fit_options
from design.sweep_grid import hinge_options as _hinge_options

SWEEP_GATHER_OPTIONS = json.dumps(
    {
        **json.loads(SWEEP_OPTIONS),
        "fabrication": _hinge_options(config["fabrication"]),
        "fit": _fit_options(config["design"]),
    },
    sort_keys=True,
    separators=(",", ":"),
)
# The cloud the gather's realised check fits each candidate to, as the design stage does (its
# arm body; docs/fit.md).  A workflow without a reconstruction (tests/slurm/Snakefile) sets
# SWEEP_ARM_CLOUD before including this file.
SWEEP_ARM_CLOUD = globals().get("SWEEP_ARM_CLOUD", f"results/{CASE}/reconstruction/points.ply")
# Runtime request per shard: the Table 1 grid of a 45-ellipse stack has 36,876
# designs; 0.5 s a design is several times what one core of this workstation
# needs (about 0.06 s with the surface metrics), so a cluster job is not killed
# at its limit.  Override per site with
# --set-resources sweep_shard:runtime=...
_SWEEP_DESIGNS = SWEEP["limit"] or 36876
_SWEEP_SHARD_MIN = 10 + int(_SWEEP_DESIGNS / SWEEP_SHARDS * 0.5 / 60)


wildcard_constraints:
    shard=r"\d+",


rule sweep_shard:
    input:
        ellipses=f"results/{CASE}/ellipses.json",
        cloud=f"results/{CASE}/cropped.ply",
    output:
        f"{SWEEP_DIR}/shards/{{shard}}.csv",
    params:
        options=SWEEP_OPTIONS,
        shards=SWEEP_SHARDS,
    benchmark:
        benchmark_tsv("sweep_shard_{shard}")
    log:
        f"logs/{CASE}/sweep_shard_{{shard}}.log",
    threads: 1
    resources:
        mem_mb=1024,
        runtime=_SWEEP_SHARD_MIN,
    # one BLAS thread: sweep-shard limits it itself (threadpoolctl, design.sweep.limit_blas_threads)
    shell:
        "orthosis --log {log} sweep-shard --ellipses {input.ellipses} --cloud {input.cloud} --shard {wildcards.shard}"
        " --shards {params.shards} --options '{params.options}' --out {output}"


rule sweep_gather:
    input:
        shards=expand(f"{SWEEP_DIR}/shards/{{shard}}.csv", shard=range(SWEEP_SHARDS)),
        ellipses=f"results/{CASE}/ellipses.json",
        cloud=f"results/{CASE}/cropped.ply",
        arm=SWEEP_ARM_CLOUD,
    output:
        designs=f"{SWEEP_DIR}/designs.csv",
        selected=f"{SWEEP_DIR}/selected.json",
        run_report=f"{SWEEP_DIR}/report.json",
    params:
        options=SWEEP_GATHER_OPTIONS,
    benchmark:
        benchmark_tsv("sweep_gather")
    log:
        f"logs/{CASE}/sweep_gather.log",
    # the realised checks of the best-scored candidates run ahead on the cores the shards left
    threads: 2
    resources:
        mem_mb=3072,
        runtime=30,
    shell:
        "orthosis --log {log} sweep-gather --shards-csv {input.shards} --ellipses {input.ellipses} --cloud {input.cloud}"
        " --arm-cloud {input.arm} --workers {threads}"
        " --options '{params.options}' --designs {output.designs} --selected {output.selected}"
        " --report {output.run_report}"


# The sweep's figures, a job beside the design stage (which needs only selected.json).
rule sweep_figures:
    input:
        designs=f"{SWEEP_DIR}/designs.csv",
        selected=f"{SWEEP_DIR}/selected.json",
        ellipses=f"results/{CASE}/ellipses.json",
        cloud=f"results/{CASE}/cropped.ply",
    output:
        violations=report(
            f"{SWEEP_DIR}/violations.png",
            caption="../report/sweep_violations.rst",
            category="Design space",
        ),
        counts=report(
            f"{SWEEP_DIR}/filter_counts.png",
            caption="../report/sweep_counts.rst",
            category="Design space",
        ),
        top=report(
            f"{SWEEP_DIR}/top_designs.png",
            caption="../report/sweep_top.rst",
            category="Design space",
        ),
    params:
        options=SWEEP_GATHER_OPTIONS,
    log:
        f"logs/{CASE}/sweep_figures.log",
    threads: 1
    resources:
        mem_mb=1024,
        runtime=10,
    shell:
        "orthosis --log {log} sweep-figures --designs {input.designs} --selected {input.selected}"
        " --ellipses {input.ellipses} --cloud {input.cloud} --options '{params.options}'"
        " --fig-violations {output.violations} --fig-counts {output.counts} --fig-top {output.top}"
